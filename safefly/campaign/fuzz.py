"""``safefly fuzz``: the safety filter's property test, run by hypothesis for N examples.

Each example is one call of :meth:`SafetyFilter.filter` on a random case: a radar array
(3–8 sectors, with or without up/down sensors, random fields of view and range), a scan
in ``boolean``, ``range`` or ``targets`` mode (ranges from 0 to beyond the range, misses,
dead sensors reporting NaN, stale readings, up to four targets per sensor with noisy
bearings), a body attitude, a pilot command up to ±10 m/s, with or without a vehicle
state, level-2 tasks (wall distance, hold altitude), a ``d_safe`` and a QP backend.
About one case in six carries exactly one bad value (a NaN or infinite command, a
command of the wrong shape, a negative range, a NaN range of a healthy fresh sensor,
array lengths that disagree, an unknown mode).

Properties: a bad case raises :class:`~safefly.errors.InputError` (nothing else; a bad
value inside one sensor's reading may instead give an answer that meets every property
below, the sensor treated as faulty); every other case returns a finite velocity inside
the speed box ``|v_i| ≤ v_max`` that meets every hard row of the braking cones and the
targets to 1e-4 m/s, except in the layer ``FALLBACK_MIN_VIOLATION``, whose reported
``max_violation`` must then be at least the rows' largest violation. The hard rows are
rebuilt here from :mod:`safefly.constraints`, independently of the filter's own check.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.errors import CampaignError, InputError

ROW_TOL = 1e-4
"""Allowed violation of a hard row [m/s]."""
BAD_FRACTION = 6
"""One case in about this many carries a bad value."""
BAD_KINDS = ("nan_command", "inf_command", "short_command", "negative_range", "nan_range",
             "length_mismatch", "unknown_mode")  # fmt: skip
"""The kinds of bad value injected."""
SENSOR_CONTENT = ("negative_range", "nan_range")
"""Bad values inside one sensor's reading: InputError, or an answer that meets every
property with that sensor treated as faulty (filters that never raise on sensor content)."""


@dataclass(frozen=True)
class FuzzReport:
    """Outcome of a fuzz run.

    Attributes
    ----------
    examples : int
        Examples asked for.
    run : int
        Examples hypothesis ran (including the shrinking of a failure).
    bad : int
        Examples with a bad value (each raised InputError, unless ``failures``).
    statuses : tuple of (str, int)
        How often each :class:`FilterStatus` answered the valid examples.
    failures : int
        0 when every property held; 1 when hypothesis found (and shrank) a counterexample.
    message : str
        The counterexample and the broken property ("" if none).
    seed : int
        Hypothesis seed.
    wall_s : float
        Wall time [s].
    """

    examples: int
    run: int
    bad: int
    statuses: tuple[tuple[str, int], ...]
    failures: int
    message: str
    seed: int
    wall_s: float

    def text(self) -> str:
        """One summary paragraph."""
        st = ", ".join(f"{k} {v}" for k, v in self.statuses)
        line = (
            f"fuzz: {self.run} examples (asked {self.examples}, seed {self.seed}) in "
            f"{self.wall_s:.1f} s: {self.failures} property failures; {self.bad} bad-value "
            f"cases raised InputError; statuses: {st}"
        )
        return line + (f"\n{self.message}" if self.message else "")


def _strategies() -> Any:
    """The hypothesis strategy of one case (imported lazily: hypothesis is optional)."""
    from hypothesis import strategies as st

    from safefly.radar import RadarConfig, sensor_specs
    from safefly.radar.scan import RadarScan
    from safefly.state import VehicleState, rotation_zxy

    @st.composite
    def case(draw: Any) -> dict[str, Any]:
        cfg = RadarConfig(
            mode=draw(st.sampled_from(["boolean", "range", "targets"])),
            n_sectors=draw(st.sampled_from([3, 4, 6, 6, 6, 8])),
            half_height=math.radians(draw(st.floats(3.0, 40.0))),
            max_range=draw(st.floats(1.5, 10.0)),
            up_down=draw(st.booleans()),
            up_down_half_angle=math.radians(draw(st.floats(5.0, 45.0))),
        )
        sensors = sensor_specs(cfg)
        n = len(sensors)
        finite = st.floats(0.0, cfg.max_range * 1.2)
        ranges = np.array(
            draw(
                st.lists(st.one_of(st.just(math.inf), st.just(0.0), finite), min_size=n, max_size=n)
            )
        )
        rare = st.integers(0, 9).map(lambda k: k == 9)
        dead = np.array(draw(st.lists(rare, min_size=n, max_size=n)))
        stale = np.array(draw(st.lists(rare, min_size=n, max_size=n)))
        ranges = np.where(dead & draw(st.booleans()), np.nan, ranges)
        t = draw(st.floats(0.0, 100.0))
        stamps = np.where(stale, t - draw(st.floats(0.2, 30.0)), t)
        euler = np.array([draw(st.floats(-0.6, 0.6)), draw(st.floats(-0.6, 0.6)),
                          draw(st.floats(-math.pi, math.pi))])  # fmt: skip
        detected = np.isfinite(ranges)
        targets: tuple = ()
        if cfg.mode == "boolean":
            ranges = np.full(n, np.nan)
        elif cfg.mode == "targets":
            tl = []
            for i, s in enumerate(sensors):
                if not np.isfinite(ranges[i]):
                    tl.append(np.zeros((0, 4)))
                    continue
                rows = []
                for _ in range(draw(st.integers(0, 4))):
                    off = np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3)))
                    u = np.asarray(s.boresight) + off
                    u = u / max(float(np.linalg.norm(u)), 1e-9)
                    rows.append([ranges[i] + draw(st.floats(0.0, 2.0)), *u])
                tl.append(np.array(rows, dtype=float).reshape(-1, 4))
            targets = tuple(tl)
        with_state = draw(st.booleans())
        state = None
        if with_state:
            x = np.zeros(12)
            x[0:3] = draw(st.lists(st.floats(0.0, 30.0), min_size=3, max_size=3))
            x[3:6] = draw(st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3))
            x[6:9] = euler
            x[9:12] = draw(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
            state = VehicleState.from_vector(t, x)
        speed = st.one_of(st.floats(-3.0, 3.0), st.floats(-10.0, 10.0))
        command = np.array(draw(st.lists(speed, min_size=3, max_size=3)))
        task_kinds = draw(st.lists(st.sampled_from(["wall_left", "wall_right", "altitude"]),
                                   max_size=2, unique=True))  # fmt: skip
        if not with_state:
            task_kinds = [k for k in task_kinds if k != "altitude"]
        bad = None
        if draw(st.integers(0, BAD_FRACTION - 1)) == 0:
            bad = draw(st.sampled_from(BAD_KINDS))
        mode = cfg.mode
        if bad == "nan_command":
            command[draw(st.integers(0, 2))] = math.nan
        elif bad == "inf_command":
            command[draw(st.integers(0, 2))] = draw(st.sampled_from([math.inf, -math.inf]))
        elif bad == "short_command":
            command = command[:2]
        elif bad in ("negative_range", "nan_range"):
            if mode == "boolean":
                bad = "unknown_mode"
            else:
                k = draw(st.integers(0, n - 1))
                dead[k], stale[k] = False, False
                stamps[k] = t
                ranges[k] = -draw(st.floats(0.01, 5.0)) if bad == "negative_range" else np.nan
                detected[k] = bool(np.isfinite(ranges[k]))
        elif bad == "length_mismatch":
            ranges = ranges[:-1]
        if bad == "unknown_mode":
            mode = draw(st.sampled_from(["sonar", "", "RANGE"]))
        scan = RadarScan(t, mode, sensors, rotation_zxy(euler), detected, ranges, stamps,
                         ~dead, targets)  # fmt: skip
        return {
            "scan": scan,
            "command": command,
            "state": state,
            "tasks": task_kinds,
            "d_safe": draw(st.sampled_from([0.5, 1.0, 2.0])),
            "backend": draw(st.sampled_from(["daqp", "osqp"])),
            "bad": bad,
        }

    return case()


def hard_rows(scan: Any, cfg: Any) -> tuple[np.ndarray, np.ndarray]:
    """The hard rows ``A v ≤ ub`` of a scan (braking cones, plus target rows in targets mode)."""
    from safefly.constraints import BrakingCone, TargetCones, read_scan

    rd = read_scan(scan, cfg.d_safe, cfg.radius, cfg.a_brake, cfg.t_delay, cfg.stale_timeout)
    rows = BrakingCone(scan.sensors, cfg.radius, *cfg.cone_samples).rows(rd, scan.rotation)
    A, ub = [rows.A], [rows.ub]
    if scan.mode == "targets":
        t = TargetCones(len(scan.sensors), cfg.max_targets, cfg.target_angle_noise,
                        cfg.radius, cfg.d_safe, cfg.a_brake, cfg.t_delay)  # fmt: skip
        tr = t.rows(scan, rd.use_targets)
        A.append(tr.A)
        ub.append(tr.ub)
    return np.vstack(A), np.concatenate(ub)


class _Checker:
    """Runs one case through a filter and asserts the properties; counts outcomes."""

    def __init__(self) -> None:
        self.filters: dict[tuple[str, float], Any] = {}
        self.statuses: dict[str, int] = {}
        self.bad = 0
        self.run = 0

    def __call__(self, case: dict[str, Any]) -> None:
        from safefly import FilterConfig, SafetyFilter
        from safefly.tasks import HoldAltitude, WallDistance

        self.run += 1
        key = (case["backend"], case["d_safe"])
        if key not in self.filters:
            cfg = FilterConfig(backend=case["backend"], d_safe=case["d_safe"])
            self.filters[key] = SafetyFilter(cfg)
        filt = self.filters[key]
        # each example is a first scan: what an earlier example left (stamps, memory,
        # attitudes, the previous output) must not decide this one's answer
        filt.reset()
        cfg = filt.config
        tasks = []
        for k in case["tasks"]:
            if k == "altitude":
                tasks.append(HoldAltitude(float(case["state"].position[2]) + 0.5))
            else:
                tasks.append(WallDistance(k.split("_")[1], 2.0, radius=cfg.radius))
        if case["bad"] is not None:
            try:
                res = filt.filter(case["command"], case["scan"], case["state"], tasks)
            except InputError:
                self.bad += 1
                return
            if case["bad"] not in SENSOR_CONTENT:
                raise AssertionError(f"bad value {case['bad']!r} did not raise InputError")
            self._check(res, case, cfg)  # a faulty sensor's content: a safe answer instead
            return
        self._check(filt.filter(case["command"], case["scan"], case["state"], tasks), case, cfg)

    def _check(self, res: Any, case: dict[str, Any], cfg: Any) -> None:
        from safefly import FilterStatus

        self.statuses[res.status.value] = self.statuses.get(res.status.value, 0) + 1
        v = np.asarray(res.velocity, dtype=float)
        assert v.shape == (3,) and np.all(np.isfinite(v)), f"non-finite output {v}"
        assert np.all(np.abs(v) <= cfg.v_max + 1e-9), f"outside the speed box: {v}"
        A, ub = hard_rows(case["scan"], cfg)
        viol = float(np.max(A @ v - ub, initial=0.0))
        assert math.isfinite(viol)
        if res.status is FilterStatus.FALLBACK_MIN_VIOLATION:
            assert res.max_violation + ROW_TOL >= viol, (res.max_violation, viol)
        else:
            assert viol <= ROW_TOL, f"hard row violated by {viol:.3g} m/s ({res.status.value})"


def run_fuzz(examples: int, seed: int = 0, shrink: bool = True) -> FuzzReport:
    """Run the property test for ``examples`` examples with hypothesis seed ``seed``.

    ``shrink=False`` reports the first counterexample as found (faster, less readable).

    Raises
    ------
    CampaignError
        ``examples`` < 1, or hypothesis is not installed.
    """
    if isinstance(examples, bool) or not isinstance(examples, int) or examples < 1:
        raise CampaignError(f"--examples: expected a positive integer, got {examples!r}")
    try:
        from hypothesis import HealthCheck, Phase, given, settings
        from hypothesis import seed as hseed
    except ImportError as exc:
        raise CampaignError(
            f"hypothesis is not installed ({exc}); pip install hypothesis"
        ) from None
    check = _Checker()

    @hseed(seed)
    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        phases=(Phase.generate, Phase.shrink) if shrink else (Phase.generate,),
        suppress_health_check=list(HealthCheck),
        print_blob=False,
    )
    @given(case=_strategies())
    def prop(case: dict[str, Any]) -> None:
        check(case)

    t0 = time.perf_counter()
    message = ""
    try:
        prop()
    except Exception as exc:  # the shrunk counterexample, as hypothesis reports it
        message = f"{type(exc).__name__}: {exc}"
        notes = getattr(exc, "__notes__", [])
        if notes:
            message += "\n" + "\n".join(notes)
    return FuzzReport(
        examples=examples,
        run=check.run,
        bad=check.bad,
        statuses=tuple(sorted(check.statuses.items())),
        failures=1 if message else 0,
        message=message,
        seed=seed,
        wall_s=time.perf_counter() - t0,
    )


def run_fuzz_parallel(examples: int, seed: int, jobs: int) -> list[FuzzReport]:
    """``jobs`` processes, each running :func:`run_fuzz` with seed ``seed + k`` and its share."""
    if jobs <= 1:
        return [run_fuzz(examples, seed)]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    shares = [examples // jobs + (1 if k < examples % jobs else 0) for k in range(jobs)]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futs = [pool.submit(run_fuzz, s, seed + k) for k, s in enumerate(shares) if s > 0]
        return [f.result() for f in futs]
