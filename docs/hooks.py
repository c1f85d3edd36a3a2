"""MkDocs hooks of the documentation site (``mkdocs build --strict``, see mkdocs.yml).

The site is the pages of ``docs/`` plus four things that live elsewhere in the repository:

* the README as the home page (``index.md``; its ``docs/`` links rewritten to site pages);
* ``CHANGELOG.md`` as ``changelog.md`` (a page's ``../CHANGELOG.md`` and ``../README.md``
  links, right on GitHub, point at ``changelog.md`` and ``index.md`` on the site);
* the notebooks of ``notebooks/`` (rendered by mkdocs-jupyter). They are executed during
  the build, unless ``SAFEFLY_DOCS_NOTEBOOKS`` names a folder of the same notebooks already
  executed, in a folder called ``notebooks`` (the test suite executes them once and builds
  the site from its copies);
* one API reference page per module of ``safefly`` (mkdocstrings, numpydoc style), grouped
  by layer as docs/architecture.md describes them. A module that no group names fails the
  build, so a new module gets a place in the reference.
"""

from __future__ import annotations

import os
import pkgutil
import re
from pathlib import Path

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.exceptions import PluginError
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files
from mkdocs.structure.pages import Page

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS_ENV = "SAFEFLY_DOCS_NOTEBOOKS"

#: API reference groups (layers of docs/architecture.md, bottom first): title -> modules.
API_GROUPS: dict[str, tuple[str, ...]] = {
    "Values and errors": ("errors", "validation", "defaults", "state", "braking_law", "jit"),
    "Onboard library": (
        "controller",
        "radar",
        "constraints",
        "tasks",
        "hqp",
        "solvers",
        "filter",
        "hybrid",
        "baselines",
    ),
    "Simulation": ("world", "model", "reference", "control", "sim"),
    "Scenarios, tools and the CLI": (
        "scenarios",
        "algorithms",
        "campaign",
        "plot",
        "replay",
        "calibrate",
        "mavlink",
        "cli",
    ),
}

#: README links that do not point into docs/, rewritten for the site.
_README_LINKS = {"notebooks/": "notebooks/01_quickstart.ipynb"}
#: Repository files outside docs/ that are site pages: file -> page.
_REPO_PAGES = {"CHANGELOG.md": "changelog.md", "README.md": "index.md"}
_LINK = re.compile(r"\]\(([^)#\s]+)")


def _modules() -> list[str]:
    import safefly

    return sorted(m.name for m in pkgutil.iter_modules(safefly.__path__))


def _api_page(name: str) -> str:
    """``safefly.<name>``: its docstring, then each public submodule in full."""
    import safefly

    module = f"safefly.{name}"
    path = Path(safefly.__path__[0]) / name
    if not path.is_dir():
        return f"::: {module}\n"
    subs = sorted(m.name for m in pkgutil.iter_modules([str(path)]) if not m.name.startswith("_"))
    parts = [f"::: {module}\n    options:\n      members: false\n"]
    parts += [f"::: {module}.{sub}\n    options:\n      heading_level: 2\n" for sub in subs]
    return "\n".join(parts)


def _notebooks() -> list[Path]:
    folder = os.environ.get(NOTEBOOKS_ENV)
    src = Path(folder).resolve() if folder else ROOT / "notebooks"
    if src.name != "notebooks":
        raise PluginError(f"{NOTEBOOKS_ENV} must name a folder called notebooks, got {src}")
    found = sorted(src.glob("*.ipynb"))
    if not found:
        raise PluginError(f"no notebooks in {src}")
    return found


def on_config(config: MkDocsConfig) -> MkDocsConfig:
    """Executed notebooks given: do not execute again. Add the notebook and API navigation."""
    if os.environ.get(NOTEBOOKS_ENV):
        config.plugins["mkdocs-jupyter"].config["execute"] = False
    grouped = [m for mods in API_GROUPS.values() for m in mods]
    missing = sorted(set(_modules()) - set(grouped))
    if missing:
        raise PluginError(
            f"safefly modules without an API reference group in docs/hooks.py: {missing}"
        )
    api = [
        {title: [f"api/{m}.md" for m in mods if m in _modules()]}
        for title, mods in API_GROUPS.items()
    ]
    notebooks = [f"notebooks/{p.name}" for p in _notebooks()]
    nav = list(config.nav or [])
    config.nav = [*nav[:-1], {"Notebooks": notebooks}, {"API reference": api}, nav[-1]]
    return config


def _readme_page() -> str:
    """The README with its links made relative to the site root."""

    def fix(m: re.Match[str]) -> str:
        target = m.group(1)
        if "://" in target:
            return m.group(0)
        if target in _README_LINKS:
            return f"]({_README_LINKS[target]}"
        if target.startswith("docs/"):
            return f"]({target.removeprefix('docs/')}"
        raise PluginError(f"README.md: no site page for the link {target!r}")

    return _LINK.sub(fix, (ROOT / "README.md").read_text(encoding="utf-8"))


def on_page_markdown(markdown: str, page: Page, **kwargs: object) -> str:
    """Links of a ``docs/`` page to the repository's README and changelog → their site pages."""
    if page.file.src_uri.count("/") or page.file.generated_by:
        return markdown
    for name, site in _REPO_PAGES.items():
        markdown = markdown.replace(f"](../{name})", f"]({site})")
        markdown = markdown.replace(f"](../{name}#", f"]({site}#")
    return markdown


@event_priority(100)  # before mkdocs-jupyter turns the notebooks into pages
def on_files(files: Files, config: MkDocsConfig) -> Files:
    """Add the home page, the changelog, the notebooks and the API pages."""
    files.append(File.generated(config, "index.md", content=_readme_page()))
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    files.append(File.generated(config, "changelog.md", content=changelog))
    for path in _notebooks():
        # a real File (src_dir = the folder above notebooks/): mkdocs-jupyter wraps it
        nb = File(
            f"notebooks/{path.name}",
            src_dir=str(path.parent.parent),
            dest_dir=config.site_dir,
            use_directory_urls=config.use_directory_urls,
        )
        files.append(nb)
    for name in _modules():
        files.append(File.generated(config, f"api/{name}.md", content=_api_page(name)))
    return files
