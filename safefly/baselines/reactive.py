"""Thesis reactive logic: velocity-vector rotation by radar sector (Algorithms 1–3).

Faithful re-implementation of thesis §4.5 (Algorithms 1 and 2) and §7.1
(Algorithm 3), *including* their known weaknesses: no distance awareness in
Algorithms 1–2, a compromise velocity that can point at an obstacle when two
sectors are active (§5.4.1), a loop-order dependent running minimum in
Algorithm 3. It is a comparison baseline, not a safety layer.

Sector mapping
--------------
The radar's horizontal sensor ``k`` looks along body azimuth ``k · 60°``
(counter-clockwise from the nose, seen from above). It is mapped to the
thesis' sector number ``k + 1``: the sector whose 60° wedge is centred on
``(j − 1) · 60°`` is thesis sector ``j``. So sector 1 looks ahead, 2 front-left,
3 rear-left, 4 behind, 5 rear-right, 6 front-right. (Fig. 4.1 of the thesis
splits sectors 1 and 6 exactly at the nose; our array has a sector centred on
the nose, so the thesis layout is turned by 30° to the left.) The rotation of
§4.5.1 for each thesis sector, positive = counter-clockwise (a left turn):

====== ======= =====================================================
sector  angle   why (thesis §4.5.1)
====== ======= =====================================================
1       −45°    clockwise, away from an obstacle ahead / front-left
2       −90°    clockwise, away from an obstacle front-left
3, 4      0°    behind the drone: ignored
5       +90°    counter-clockwise, away from an obstacle on the right
6       +45°    counter-clockwise, away from an obstacle front-right
====== ======= =====================================================

Up/down-looking sensors are not part of the thesis' logic and are ignored, as
are sensors flagged unhealthy (treated as "nothing seen").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from safefly.baselines._common import (
    heading,
    positive,
    reference_velocity,
    rot_z,
    saturate,
    table_options,
)
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.defaults import V_MAX
from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan

SECTOR_ROTATION = MappingProxyType(
    {1: -np.pi / 4, 2: -np.pi / 2, 3: 0.0, 4: 0.0, 5: np.pi / 2, 6: np.pi / 4}
)
"""Rotation R(sector) of thesis §4.5.1 about world z [rad], positive = counter-clockwise."""

ALGORITHMS = (1, 2, 3)
COMBINES = ("vectors", "angles")


def thesis_sector(boresight: np.ndarray) -> int | None:
    """Thesis sector number (1–6) of a sensor from its body-frame boresight.

    Parameters
    ----------
    boresight : ndarray, shape (3,)
        Unit sensor axis, body frame.

    Returns
    -------
    int or None
        ``round(azimuth / 60°) mod 6 + 1``; None for an up/down-looking sensor
        (``|b_z| > 0.7``).
    """
    b = np.asarray(boresight, dtype=float)
    if abs(b[2]) > 0.7:
        return None
    az = float(np.arctan2(b[1], b[0]))
    return int(np.round(az / (np.pi / 3))) % 6 + 1


def rotate(v_ref: np.ndarray, sector: int) -> np.ndarray:
    """``v_ref`` rotated by ``R(sector)`` about world z, shape (3,) [m/s]."""
    return rot_z(SECTOR_ROTATION[sector]) @ v_ref


def reactive_velocity(
    v_ref: np.ndarray,
    active: Mapping[int, float],
    algorithm: int,
    min_distance: float = np.inf,
    combine: str = "vectors",
) -> np.ndarray:
    """One call of thesis Algorithm 1, 2 or 3.

    Parameters
    ----------
    v_ref : ndarray, shape (3,)
        Reference velocity (world frame) [m/s].
    active : mapping int -> float
        Active thesis sectors (1–6) and the range measured in each [m] (only
        Algorithm 3 reads the range; pass ``nan`` otherwise).
    algorithm : {1, 2, 3}
        1: the highest-numbered active sector alone rotates ``v_ref`` (§4.5.1);
        2: mean of ``R(sector) v_ref`` over active sectors (§4.5.2);
        3: as 2, but a sector whose range is ``≤`` the running ``min_distance``
        (visited in sector order 1…6, the minimum updated as it goes) contributes
        ``2 · R(sector) v_ref`` (§7.1).
    min_distance : float
        Initial value of Algorithm 3's running minimum [m] (the listing leaves it
        unset; ``inf`` makes the first active sector always count double).
    combine : {"vectors", "angles"}
        Algorithm 2 only. ``"vectors"`` (the listing): mean of the rotated vectors.
        ``"angles"`` (the narrative of §5.4.1): one rotation by the *sum* of the
        sectors' angles, so sectors 2 and 6 give −90° + 45° = −45°.

    Returns
    -------
    ndarray, shape (3,)
        ``v_new`` [m/s]; ``v_ref`` unchanged when no sector is active.
    """
    if algorithm not in ALGORITHMS:
        raise ConfigError(f"reactive algorithm: expected 1, 2 or 3, got {algorithm!r}")
    v_ref = np.asarray(v_ref, dtype=float)
    sectors = sorted(s for s in active if s in SECTOR_ROTATION)
    if not sectors:
        return v_ref.copy()
    if algorithm == 1:
        return rotate(v_ref, sectors[-1])
    if combine not in COMBINES:
        raise ConfigError(f"reactive combine: expected one of {COMBINES}, got {combine!r}")
    if algorithm == 2 and combine == "angles":
        return rot_z(sum(SECTOR_ROTATION[s] for s in sectors)) @ v_ref
    v_middle = np.zeros(3)
    run_min = float(min_distance)
    for s in sectors:
        v_sector = rotate(v_ref, s)
        if algorithm == 3:
            d = float(active[s])
            if not np.isfinite(d):
                raise InputError(f"reactive algorithm 3: sector {s} has no range ({d})")
            if d <= run_min:
                run_min = d
                v_sector = 2.0 * v_sector
        v_middle = v_middle + v_sector
    return v_middle / len(sectors)


def active_sectors(scan: RadarScan) -> dict[int, float]:
    """Thesis sectors with a healthy detection and their ranges [m] (``nan`` in boolean mode)."""
    out: dict[int, float] = {}
    for i, spec in enumerate(scan.sensors):
        if not (bool(scan.detected[i]) and bool(scan.healthy[i])):
            continue
        s = thesis_sector(spec.boresight)
        if s is None:
            continue
        r = float(scan.ranges[i])
        out[s] = min(out.get(s, np.inf), r) if np.isfinite(r) else out.get(s, r)
    return out


@dataclass(frozen=True)
class ReactiveDiagnostics(TickDiagnostics):
    """:class:`ReactiveController`'s diagnostics of one tick.

    Attributes
    ----------
    active_sectors : tuple of int
        Thesis sector numbers that see something, sorted.
    v_ref : ndarray, shape (3,), or None
        The desired velocity before the reactive logic [m/s].
    """

    active_sectors: tuple[int, ...] = ()
    v_ref: np.ndarray | None = None


class ReactiveController:
    """The thesis' reactive logic as a :class:`~safefly.controller.HighLevelController`.

    Parameters
    ----------
    scenario : Scenario or None
        Read for nothing but kept for the common factory signature.
    algorithm : {1, 2, 3}
        Which thesis algorithm (see :func:`reactive_velocity`).
    k_goal : float
        Gain of ``v_ref = sat(k_goal (goal − p), v_max)`` [1/s].
    v_max : float
        Output saturation [m/s] (thesis: 3).
    min_distance : float
        Algorithm 3's initial running minimum [m].
    combine : {"vectors", "angles"}
        Algorithm 2's combination rule (see :func:`reactive_velocity`).

    Notes
    -----
    The heading is held toward the *desired* path (direction of ``v_ref``), so the
    sectors keep their meaning while the rotated velocity steers (thesis §4.5.1).
    """

    def __init__(
        self,
        scenario: Any = None,
        *,
        algorithm: int = 2,
        k_goal: float = 1.0,
        v_max: float = V_MAX,
        min_distance: float = np.inf,
        combine: str = "vectors",
    ) -> None:
        if algorithm not in ALGORITHMS:
            raise ConfigError(f"reactive algorithm: expected 1, 2 or 3, got {algorithm!r}")
        self.algorithm = int(algorithm)
        self.k_goal = positive("k_goal", k_goal)
        self.v_max = positive("v_max", v_max)
        self.min_distance = positive("min_distance", min_distance, allow_inf=True)
        if combine not in COMBINES:
            raise ConfigError(f"reactive combine: expected one of {COMBINES}, got {combine!r}")
        self.combine = combine

    def reset(self) -> None:
        """No internal state."""

    def update(self, obs: Observation) -> Command:
        """Rotate ``v_ref`` by the active sectors of ``obs.scan`` (world frame) [m/s]."""
        v_ref = reference_velocity(obs, self.k_goal, self.v_max)
        active: dict[int, float] = {}
        if obs.scan is not None:
            if self.algorithm == 3 and obs.scan.mode == "boolean":
                raise InputError("reactive algorithm 3 needs radar ranges; the scan is boolean")
            active = active_sectors(obs.scan)
        v_new = reactive_velocity(v_ref, active, self.algorithm, self.min_distance, self.combine)
        v_cmd = saturate(v_new, self.v_max)
        return Command(
            mode="velocity",
            target=v_cmd,
            yaw=heading(v_ref, obs.state.yaw),
            diagnostics=ReactiveDiagnostics(
                intervention=float(np.linalg.norm(v_cmd - v_ref)),
                active_sectors=tuple(sorted(active)),
                v_ref=v_ref,
            ),
        )


def active_from_sequence(sectors: Sequence[int]) -> dict[int, float]:
    """Convenience: a boolean-mode ``active`` mapping from a list of thesis sectors."""
    return {int(s): float("nan") for s in sectors}


REACTIVE_OPTIONS = ("algorithm", "k_goal", "v_max", "min_distance", "combine")


def make_reactive(scenario: Any) -> ReactiveController:
    """Registry factory: options from the scenario's ``[filter.reactive]`` table."""
    return ReactiveController(scenario, **table_options(scenario, "reactive", REACTIVE_OPTIONS))
