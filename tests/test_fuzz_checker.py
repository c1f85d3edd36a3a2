"""The fuzz harness judges each example on its own: no state leaks between examples.

The case is the one ``safefly fuzz --examples 100000`` (seed 0) reported as flaky: a
sector reading 0 m, judged after an example whose stamp for that sector was later, so
that the filter (then cached across examples) took the sector for faulty ("stamp went
back") and blocked it at the margin, while the checker rebuilt the rows of the reading
itself: 0.06 m/s over them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from safefly.campaign.fuzz import _Checker
from safefly.radar.scan import RadarScan, SensorSpec

T = 83.61666572146925


def scan() -> RadarScan:
    b = [(1, 0, 0), (0.5, 0.8660254, 0), (-0.5, 0.8660254, 0), (-1, 0, 0), (-0.5, -0.8660254, 0),
         (0.5, -0.8660254, 0)]  # fmt: skip
    sensors = tuple(
        SensorSpec(f"s{i + 1}", np.array(d) / np.linalg.norm(d), np.pi / 6, 0.34076, 2.00001)
        for i, d in enumerate(b)
    )
    c, s = 0.929517287, 0.368778543  # rolled 21.6°
    u, _, vt = np.linalg.svd(np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]]))
    ranges = np.array([1.01289626, np.inf, 1.75383013, 2.31898765, 1.0, 0.0])
    stamps = np.array([T] * 5 + [T - 0.2])
    return RadarScan(T, "range", sensors, u @ vt, np.isfinite(ranges), ranges, stamps,
                     np.ones(6, dtype=bool), ())  # fmt: skip


def case(sc: RadarScan, command) -> dict:
    return {"scan": sc, "command": np.asarray(command, dtype=float), "state": None,
            "tasks": ["wall_right", "wall_left"], "d_safe": 0.5, "backend": "daqp",
            "bad": None}  # fmt: skip


def test_an_earlier_examples_stamps_do_not_decide_the_next_one():
    sc = scan()
    stamps = np.full(6, T - 0.6)
    stamps[5] = T - 0.1  # later than this example's stamp of s6
    before = dataclasses.replace(
        sc, t=T - 0.1, stamps=stamps, ranges=np.full(6, np.inf), detected=np.zeros(6, bool)
    )
    check = _Checker()
    check(case(before, np.zeros(3)))
    check(case(sc, [-1e-12, 0.0, -9.3429316]))  # judged as the first scan it is
    assert check.run == 2
