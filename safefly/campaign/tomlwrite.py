"""Write scenario tables as TOML text that :mod:`tomllib` reads back exactly.

Only what scenario files hold: strings, bools, ints, finite floats, lists, tables. At the
top level a list of tables becomes an array of tables (``[[obstacles]]``); deeper down
tables and lists of tables are written inline (``commands = [ { t = 0.0, v = [...] } ]``).
Floats are written with :func:`repr`, so every value round-trips bit for bit.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from safefly.errors import InputError


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise InputError(f"TOML cannot hold the non-finite number {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_value(e)}" for k, e in v.items()) + " }"
    raise InputError(f"TOML cannot hold a {type(v).__name__}: {v!r}")


def _key(k: str) -> str:
    bare = k and all(c.isalnum() or c in "-_" for c in k)
    return k if bare else json.dumps(k)


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(e, Mapping) for e in v)


def dumps(data: Mapping[str, Any], header: str = "") -> str:
    """TOML text of ``data`` (see module doc); ``header`` lines become ``#`` comments."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    scalars = {k: v for k, v in data.items() if not isinstance(v, Mapping)}
    scalars = {k: v for k, v in scalars.items() if not _is_table_list(v)}
    for k, v in scalars.items():
        lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in data.items():
        if k in scalars:
            continue
        tables = v if _is_table_list(v) else [v]
        for t in tables:
            lines.append("")
            lines.append(f"[[{_key(k)}]]" if _is_table_list(v) else f"[{_key(k)}]")
            lines.extend(f"{_key(kk)} = {_value(vv)}" for kk, vv in t.items())
    return "\n".join(lines) + "\n"
