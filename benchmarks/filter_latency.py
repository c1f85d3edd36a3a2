"""Latency of ``SafetyFilter.filter`` over a synthetic flight sequence of scans.

A drone flies a slow loop in a 20 m tank with a cylinder (valve) in it; each tick the
six sectors + up/down sensors report the exact nearest-surface range of walls, floor,
roof and cylinder (a light-weight stand-in for the radar model), the pilot pushes
toward a wall, and the filter is called once (OSQP warm-started). Prints median, p95 and
p99 of the wall time of ``filter()`` [µs] per backend, its thread CPU time (robust to other
processes on a shared machine), and the split into the QP backend time and the Python /
numpy work outside it; ``+memory`` rows pass the vehicle state, so the detection memory
and its rows run too (what a controller flies). Targets: median ≤ 100 µs, p99 ≤ 500 µs.

Usage::

    python benchmarks/filter_latency.py [--ticks 2000] [--backends osqp daqp]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import time

import numpy as np

from safefly import FilterConfig, SafetyFilter
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.state import VehicleState, rotation_zxy

TANK = 20.0
CYL_C, CYL_R = np.array([10.0, 10.0]), 1.0


def sensors() -> tuple[SensorSpec, ...]:
    """The thesis ring (six 60° sectors, ±15°, 5 m) with 15° up/down pyramids."""
    return sensor_specs(RadarConfig(up_down=True, up_down_half_angle=math.radians(15)))


def ranges_at(p: np.ndarray, R: np.ndarray, specs: tuple[SensorSpec, ...]) -> np.ndarray:
    """Approximate sector ranges: boresight ray plus ±half-width rays vs walls and cylinder."""
    out = np.full(len(specs), np.inf)
    for i, s in enumerate(specs):
        best = np.inf
        for da in (-s.half_width, 0.0, s.half_width):
            b = np.asarray(s.boresight, dtype=float)
            if abs(b[2]) < 0.9:
                c, sn = math.cos(da), math.sin(da)
                b = np.array([c * b[0] - sn * b[1], sn * b[0] + c * b[1], 0.0])
            d = R @ b
            for k in range(3):
                if d[k] > 1e-9:
                    best = min(best, (TANK - p[k]) / d[k])
                elif d[k] < -1e-9:
                    best = min(best, -p[k] / d[k])
            dxy = d[:2]
            a = dxy @ dxy
            if a > 1e-9:
                f = p[:2] - CYL_C
                bq = 2 * f @ dxy
                cq = f @ f - CYL_R**2
                disc = bq * bq - 4 * a * cq
                if disc >= 0:
                    t = (-bq - math.sqrt(disc)) / (2 * a)
                    if t > 0:
                        best = min(best, t)
        out[i] = best if best <= s.max_range else np.inf
    return out


def flight(n: int) -> list[tuple[np.ndarray, RadarScan, VehicleState]]:
    specs = sensors()
    seq = []
    for k in range(n):
        t = 0.05 * k
        p = np.array(
            [
                10 + 7.5 * math.cos(0.05 * t),
                10 + 7.5 * math.sin(0.05 * t),
                3 + 2 * math.sin(0.1 * t),
            ]
        )
        eul = np.array([0.05 * math.sin(t), 0.05 * math.cos(t), 0.05 * t + 1.0])
        R = rotation_zxy(eul)
        r = ranges_at(p, R, specs)
        scan = RadarScan.from_ranges(r, specs, t=t, rotation=R)
        v = np.array([2.5 * math.cos(0.3 * t), 2.5 * math.sin(0.3 * t), -0.5])
        vel = np.array([-0.375 * math.sin(0.05 * t), 0.375 * math.cos(0.05 * t), 0.0])
        state = VehicleState(t, p, vel, eul, np.zeros(3))
        seq.append((v, scan, state))
    return seq


def run(
    backend: str, seq: list[tuple[np.ndarray, RadarScan, VehicleState]], memory: bool = False
) -> dict[str, np.ndarray | dict]:
    """Filter every tick once; wall and CPU time of each call [µs] and the QP split.

    With ``memory`` the vehicle state goes in too (detection memory, reachable rows).
    """
    f = SafetyFilter(FilterConfig(backend=backend))
    for v, s, st in seq[:50]:
        f.filter(v, s, st if memory else None)
    f.reset()
    wall = np.empty(len(seq))
    cpu = np.empty(len(seq))
    qp = np.empty(len(seq))
    statuses: dict[str, int] = {}
    gc.disable()
    for i, (v, s, st) in enumerate(seq):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        res = f.filter(v, s, st if memory else None)
        wall[i] = (time.perf_counter() - t0) * 1e6
        cpu[i] = (time.thread_time() - c0) * 1e6
        qp[i] = res.solve_us
        statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
    gc.enable()
    return {"wall": wall, "cpu": cpu, "qp": qp, "outside": wall - qp, "statuses": statuses}


def _load() -> str:
    try:
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        return "load average unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--backends", nargs="+", default=["osqp", "daqp"])
    args = ap.parse_args()
    seq = flight(args.ticks)
    print(f"{args.ticks} ticks, 8 sensors (6 sectors + up/down), range mode; {_load()}")
    print(
        "wall = filter() wall time; cpu = its thread CPU time (insensitive to preemption by "
        "other processes); QP = backend time; outside = wall - QP  [µs]"
    )
    print(
        f"{'backend':<14}{'wall p50':>9}{'p95':>8}{'p99':>8}{'cpu p50':>9}{'p99':>8}"
        f"{'QP p50':>8}{'p99':>8}{'out p50':>9}{'p99':>8}  statuses"
    )
    for b, memory in [(b, m) for b in args.backends for m in (False, True)]:
        r = run(b, seq, memory)
        w, c, q, o = r["wall"], r["cpu"], r["qp"], r["outside"]
        name = b + ("+memory" if memory else "")
        pct = np.percentile
        print(
            f"{name:<14}{np.median(w):>9.1f}{pct(w, 95):>8.1f}{pct(w, 99):>8.1f}"
            f"{np.median(c):>9.1f}{pct(c, 99):>8.1f}"
            f"{np.median(q):>8.1f}{pct(q, 99):>8.1f}{np.median(o):>9.1f}{pct(o, 99):>8.1f}"
            f"  {r['statuses']}"
        )
    print(_load())


if __name__ == "__main__":
    main()
