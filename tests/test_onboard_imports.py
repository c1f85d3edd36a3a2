"""The onboard filter imports nothing of the simulation (a fresh interpreter checks)."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("casadi", "safefly.sim", "safefly.world", "safefly.model", "safefly.radar.array")


def test_import_safefly_leaves_the_simulation_out() -> None:
    code = (
        "import sys, safefly\n"
        "from safefly import SafetyFilter, RadarScan\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_lazy_names_still_import() -> None:
    from safefly.model import hover_trim
    from safefly.radar import RadarArray

    assert callable(hover_trim) and RadarArray.__name__ == "RadarArray"
