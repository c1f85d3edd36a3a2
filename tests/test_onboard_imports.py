"""The package's layers point down: values → onboard → simulation → wiring.

Two checks. A fresh interpreter that imports ``safefly`` (or every onboard module)
loads nothing of the simulation and no casadi. And the import graph of the package
source, read with :mod:`ast` (module-level imports, imports inside functions, and
``importlib.import_module("...")`` with a literal name), has no edge from a module to a
higher layer. The checker is run on a synthetic package with one upward import to
show that it finds it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

import safefly

LAYERS = ("values", "onboard", "simulation", "wiring")
"""Bottom to top; a module may import its own layer and the ones below it."""

LAYER_OF: Mapping[str, str] = {
    # the facade exports the onboard names (SafetyFilter, RadarScan, ...)
    "safefly": "onboard",
    "safefly.errors": "values",
    "safefly.validation": "values",
    "safefly.state": "values",
    "safefly.defaults": "values",
    "safefly.braking_law": "values",
    "safefly.jit": "values",
    "safefly.controller": "onboard",
    "safefly.radar": "onboard",
    "safefly.constraints": "onboard",
    "safefly.tasks": "onboard",
    "safefly.hqp": "onboard",
    "safefly.solvers": "onboard",
    "safefly.filter": "onboard",
    "safefly.hybrid": "onboard",
    "safefly.baselines": "onboard",
    "safefly.radar.array": "simulation",
    "safefly.radar.faults": "simulation",
    "safefly.world": "simulation",
    "safefly.model": "simulation",
    "safefly.reference": "simulation",
    "safefly.control": "simulation",
    "safefly.sim": "simulation",
    "safefly.algorithms": "wiring",
    "safefly.scenarios": "wiring",
    "safefly.campaign": "wiring",
    "safefly.plot": "wiring",
    "safefly.replay": "wiring",
    "safefly.calibrate": "wiring",
    "safefly.mavlink": "wiring",
    "safefly.cli": "wiring",
}
"""Layer of each top-level module and package; a submodule takes the layer of its
longest listed prefix, so ``safefly.radar.array`` is simulation inside the onboard
``safefly.radar`` package. Every top-level name must be listed."""

LAZY_EXPORTS: frozenset[tuple[str, str]] = frozenset({("safefly.radar", "safefly.radar.array")})
"""Upward imports allowed: a package's ``__getattr__`` (PEP 562) that loads a name only
when it is asked for, so importing the package does not (the fresh-interpreter test
checks it)."""

NO_CASADI = ("values", "onboard")
"""Layers that must not import casadi, even inside a function."""

PACKAGE_DIR = Path(safefly.__file__).resolve().parent


@dataclass(frozen=True)
class Edge:
    """One import found in the source: ``importer`` needs ``imported`` (at ``line``);
    ``lazy_export`` when it sits in the importer's module-level ``__getattr__``."""

    importer: str
    imported: str
    line: int
    lazy_export: bool


def module_names(root: Path, package: str = "safefly") -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under the package ``root``."""
    out: dict[str, Path] = {}
    for path in sorted(root.rglob("*.py")):
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def layer_of(module: str, table: Mapping[str, str] = LAYER_OF) -> str:
    """Layer of ``module``: the entry of its longest prefix in ``table``.

    Raises
    ------
    KeyError
        The module's top-level name (``safefly.X``) is not in the table.
    """
    parts = module.split(".")
    top = ".".join(parts[:2])
    if top not in table:
        raise KeyError(f"{top} has no layer: add it to LAYER_OF in {Path(__file__).name}")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in table:
            return table[prefix]
    raise KeyError(module)  # pragma: no cover - the top-level name is listed


def _resolve(node: ast.ImportFrom, importer: str, is_package: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _lazy_function(tree: ast.AST) -> ast.FunctionDef | None:
    for node in getattr(tree, "body", []):
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            return node
    return None


def _bound_names(tree: ast.AST) -> set[str]:
    """Names a module binds when it runs (imports, assignments, defs at top level)."""
    out: set[str] = set()
    for node in getattr(tree, "body", []):
        if isinstance(node, ast.Import | ast.ImportFrom):
            out |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            out |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
    return out


@dataclass(frozen=True)
class _Facade:
    """A package ``__init__`` with a PEP 562 ``__getattr__``: what it binds when it runs
    and the modules its ``__getattr__`` loads for any other name."""

    bound: frozenset[str]
    lazy: tuple[str, ...]


def _imports(
    tree: ast.AST,
    importer: str,
    is_package: bool,
    known: set[str],
    facades: Mapping[str, _Facade],
) -> Iterator[Edge]:
    """Every import in ``tree``. ``from pkg import name`` of a name only a facade's
    ``__getattr__`` provides counts as importing the modules that ``__getattr__`` loads."""
    lazy = _lazy_function(tree)
    lazy_lines = (
        set() if lazy is None else {n.lineno for n in ast.walk(lazy) if hasattr(n, "lineno")}
    )
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node, importer, is_package)
            for a in node.names:
                sub = f"{base}.{a.name}"
                facade = facades.get(base)
                if sub in known:
                    names.append(sub)
                elif facade is not None and a.name not in facade.bound:
                    names.extend(facade.lazy)
                else:
                    names.append(base)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names = [node.args[0].value]
        for name in names:
            yield Edge(importer, name, node.lineno, node.lineno in lazy_lines)


def import_graph(root: Path, package: str = "safefly") -> list[Edge]:
    """Every import of every module under the package directory ``root``."""
    files = module_names(root, package)
    known = set(files)
    trees = {m: ast.parse(p.read_text(encoding="utf-8"), filename=str(p)) for m, p in files.items()}
    facades: dict[str, _Facade] = {}
    for module, tree in trees.items():
        lazy = _lazy_function(tree)
        if lazy is not None and files[module].name == "__init__.py":
            inner = _imports(ast.Module(body=[lazy], type_ignores=[]), module, True, known, {})
            facades[module] = _Facade(
                frozenset(_bound_names(tree)), tuple(e.imported for e in inner)
            )
    edges: list[Edge] = []
    for module, tree in trees.items():
        is_package = files[module].name == "__init__.py"
        edges.extend(_imports(tree, module, is_package, known, facades))
    return edges


def _loaded(edge: Edge) -> list[str]:
    """What importing ``edge.imported`` runs: its parent packages' ``__init__`` (all but
    the top package's and the importer's own) and the module itself."""
    parts = edge.imported.split(".")
    names = [".".join(parts[:n]) for n in range(2, len(parts) + 1)]
    return [n for n in names if n != edge.importer and not edge.importer.startswith(n + ".")]


def upward_imports(
    edges: list[Edge],
    table: Mapping[str, str] = LAYER_OF,
    allowed: frozenset[tuple[str, str]] = LAZY_EXPORTS,
    package: str = "safefly",
) -> list[str]:
    """The imports that load a higher layer (or casadi into a low one), one line each."""
    bad = []
    for e in edges:
        low = LAYERS.index(layer_of(e.importer, table))
        top = e.imported.split(".")[0]
        if top == "casadi" and LAYERS[low] in NO_CASADI:
            bad.append(f"{e.importer}:{e.line} ({LAYERS[low]}) imports casadi")
        if top != package or (e.lazy_export and (e.importer, e.imported) in allowed):
            continue
        high = max((LAYERS.index(layer_of(n, table)) for n in _loaded(e)), default=low)
        if high > low:
            bad.append(
                f"{e.importer}:{e.line} ({LAYERS[low]}) imports {e.imported} ({LAYERS[high]})"
            )
    return sorted(set(bad))


# ---------------------------------------------------------------- the package


def test_every_import_of_the_package_points_down() -> None:
    edges = import_graph(PACKAGE_DIR)
    found = {(e.importer, e.imported) for e in edges}
    # the parser sees module-level, function-level and lazy imports
    assert ("safefly.filter.core", "safefly.solvers.registry") in found
    assert ("safefly.algorithms", "safefly.hybrid.controller") in found
    assert ("safefly.radar", "safefly.radar.array") in found
    assert len(found) > 300
    assert upward_imports(edges) == []


def test_every_module_has_a_layer() -> None:
    for module in module_names(PACKAGE_DIR):
        assert layer_of(module) in LAYERS


def _fresh(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_import_safefly_leaves_the_simulation_out() -> None:
    heavy = ("casadi", "safefly.sim", "safefly.world", "safefly.model", "safefly.radar.array")
    code = (
        "import sys, safefly\n"
        "from safefly import SafetyFilter, RadarScan\n"
        f"print([m for m in {heavy!r} if m in sys.modules])\n"
    )
    assert _fresh(code) == "[]"


def test_the_onboard_modules_load_nothing_above_them() -> None:
    onboard = [m for m in module_names(PACKAGE_DIR) if layer_of(m) in ("values", "onboard")]
    assert "safefly.hqp.cascade" in onboard and "safefly.hybrid.controller" in onboard
    code = (
        "import importlib, sys\n"
        f"for m in {onboard!r}:\n"
        "    importlib.import_module(m)\n"
        "print(sorted(m for m in sys.modules if m == 'casadi' or m.startswith('safefly.')))\n"
    )
    loaded = ast.literal_eval(_fresh(code))
    assert "casadi" not in loaded
    above = [m for m in loaded if m != "casadi" and layer_of(m) not in ("values", "onboard")]
    assert above == []


def test_the_lazy_names_still_import() -> None:
    from safefly.model import hover_trim
    from safefly.radar import RadarArray

    assert callable(hover_trim) and RadarArray.__name__ == "RadarArray"


# ---------------------------------------------------------------- the checker


def _package(tmp_path: Path, files: Mapping[str, str]) -> Path:
    root = tmp_path / "safefly"
    for rel, text in {"__init__.py": "", **files}.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


CLEAN = {
    "errors.py": "",
    "filter/__init__.py": "from safefly.filter.core import run\n",
    "filter/core.py": "from safefly.errors import InputError\n\ndef run():\n    return 1\n",
    "sim/__init__.py": "",
    "sim/loop.py": "from safefly.filter.core import run\n",
}


def test_the_checker_passes_a_clean_graph(tmp_path: Path) -> None:
    assert upward_imports(import_graph(_package(tmp_path, CLEAN))) == []


@pytest.mark.parametrize(
    "code",
    [
        "from safefly.sim.loop import X\n",
        "def f():\n    from safefly.sim import loop\n",
        "def f():\n    import safefly.sim.loop as loop\n",
        "import importlib\n\ndef f():\n    return importlib.import_module('safefly.sim.loop')\n",
        "from ..sim import loop\n",
        "def __getattr__(name):\n    from safefly.sim.loop import X\n",
    ],
    ids=["module-level", "in-function", "import-as", "import_module", "relative", "getattr"],
)
def test_the_checker_finds_one_upward_import(tmp_path: Path, code: str) -> None:
    root = _package(tmp_path, {**CLEAN, "filter/extra.py": code})
    bad = upward_imports(import_graph(root))
    assert len(bad) == 1 and bad[0].startswith("safefly.filter.extra:"), bad
    assert "(onboard) imports safefly.sim" in bad[0]


def test_the_checker_finds_casadi_in_the_onboard_part(tmp_path: Path) -> None:
    root = _package(tmp_path, {**CLEAN, "filter/extra.py": "def f():\n    import casadi\n"})
    assert upward_imports(import_graph(root)) == ["safefly.filter.extra:2 (onboard) imports casadi"]


def test_the_checker_wants_a_layer_for_every_top_level_module(tmp_path: Path) -> None:
    root = _package(tmp_path, {**CLEAN, "newthing.py": "from safefly.errors import X\n"})
    with pytest.raises(KeyError, match=r"safefly\.newthing has no layer"):
        upward_imports(import_graph(root))


def test_the_checker_counts_the_parent_package(tmp_path: Path) -> None:
    """Importing ``safefly.sim.types`` runs ``safefly/sim/__init__.py`` first."""
    table = {**LAYER_OF, "safefly.sim.types": "onboard"}
    files = {**CLEAN, "sim/types.py": "", "filter/extra.py": "from safefly.sim.types import T\n"}
    bad = upward_imports(import_graph(_package(tmp_path, files)), table)
    assert bad == ["safefly.filter.extra:1 (onboard) imports safefly.sim.types (simulation)"]


FACADE = (
    "from importlib import import_module\n"
    "from safefly.radar.scan import RadarScan\n\n"
    "def __getattr__(name):\n"
    "    return import_module('safefly.radar.array').RadarArray\n"
)


def test_the_checker_sees_through_a_lazy_export(tmp_path: Path) -> None:
    """The facade's own lazy import is allowed; asking it for the lazy name is not."""
    files = {**CLEAN, "radar/__init__.py": FACADE, "radar/scan.py": "", "radar/array.py": ""}
    assert upward_imports(import_graph(_package(tmp_path, files))) == []
    files["filter/extra.py"] = "from safefly.radar import RadarScan\n"
    assert upward_imports(import_graph(_package(tmp_path, files))) == []
    files["filter/extra.py"] = "def f():\n    from safefly.radar import RadarArray\n"
    bad = upward_imports(import_graph(_package(tmp_path, files)))
    assert bad == ["safefly.filter.extra:2 (onboard) imports safefly.radar.array (simulation)"]
