"""FlightLog: the record of one closed-loop run.

Sampling: every array has one row per **attitude-controller sample** (100 Hz by
default): row 0 is the initial state at ``t = 0`` and each high-level tick of
``n_att`` attitude periods appends ``n_att`` rows (the state at the end of each
attitude period). Quantities that change only once per high-level tick (pilot
request, command, controller diagnostics, reference) are held (zero-order hold) over
the rows of their tick; ``tick`` gives the tick index of each row. Row 0 carries
the values of tick 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from safefly.errors import InputError

_VEC3 = (
    "position",
    "velocity",
    "euler",
    "omega",
    "ref_position",
    "ref_velocity",
    "pilot_velocity",
    "pilot_goal",
    "target",
)
_SCALAR = ("t", "intervention", "solve_us", "clearance", "ttc")
_META = ("scenario", "algorithm", "dt_tick", "dt_att", "sim_wall_s", "radius", "stopped_early")
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class FlightLog:
    """Arrays of one run, ``N`` rows at the attitude rate (see module doc).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time [s].
    tick : ndarray of int, shape (N,)
        High-level tick index of each row.
    position, velocity : ndarray, shape (N, 3)
        World position [m] and velocity [m/s] of the centre of mass.
    euler : ndarray, shape (N, 3)
        Z-X-Y Euler angles (roll, pitch, yaw) [rad].
    omega : ndarray, shape (N, 3)
        Body rates [rad/s].
    ref_position, ref_velocity : ndarray, shape (N, 3)
        Reference-filter position [m] and velocity [m/s] (the "desired" state),
        at the end of the row's tick.
    pilot_velocity : ndarray, shape (N, 3)
        Pilot stick velocity [m/s]; ``nan`` when the pilot gives none.
    pilot_goal : ndarray, shape (N, 3)
        Pilot waypoint [m]; ``nan`` when none.
    target : ndarray, shape (N, 3)
        The controller's command target: a waypoint [m] or a velocity [m/s].
    target_is_velocity : ndarray of bool, shape (N,)
        True where the command was in velocity mode.
    status : ndarray of str, shape (N,)
        Controller status string (``TickDiagnostics.status``; "" when it has none).
    intervention : ndarray, shape (N,)
        ``‖v_cmd − v_pilot‖`` [m/s] (``TickDiagnostics.intervention``, or computed for a
        velocity command with a stick pilot); ``nan`` when undefined.
    solve_us : ndarray, shape (N,)
        Filter solve time [µs] (``TickDiagnostics.solve_us``); ``nan`` when not reported.
    override : ndarray of bool, shape (N,)
        ``TickDiagnostics.override``: the controller changed the pilot's request.
    clearance : ndarray, shape (N,)
        ``world.distance(p) − radius`` [m]: body sphere to the nearest surface.
    ttc : ndarray, shape (N,)
        The filter's time to collision of the pilot's command (thesis eq. 4.2,
        ``TickDiagnostics.ttc``) [s]; ``inf`` when nothing is approached, ``nan`` when the
        controller reports none.  Optional (``nan`` everywhere when omitted).
    forces : ndarray, shape (N, 4)
        Rotor forces [N] during the attitude period ending at the row (row 0: tick 0's first).
    scenario, algorithm : str
        Names of the scenario and the high-level controller.
    dt_tick, dt_att : float
        High-level and attitude periods [s].
    sim_wall_s : float
        Wall-clock time the simulation loop took [s].
    radius : float
        Body-sphere radius used for the clearance [m].
    stopped_early : bool
        The run stopped at a collision before its duration.
    """

    t: np.ndarray
    tick: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    ref_position: np.ndarray
    ref_velocity: np.ndarray
    pilot_velocity: np.ndarray
    pilot_goal: np.ndarray
    target: np.ndarray
    target_is_velocity: np.ndarray
    status: np.ndarray
    intervention: np.ndarray
    solve_us: np.ndarray
    override: np.ndarray
    clearance: np.ndarray
    forces: np.ndarray
    ttc: np.ndarray | None = None
    scenario: str = ""
    algorithm: str = ""
    dt_tick: float = 0.05
    dt_att: float = 0.01
    sim_wall_s: float = 0.0
    radius: float = 0.0
    stopped_early: bool = False

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0]
        if self.ttc is None:
            object.__setattr__(self, "ttc", np.full(n, np.nan))
        for f in fields(self):
            if f.name in _META:
                continue
            a = np.asarray(getattr(self, f.name))
            if a.shape[0] != n:
                raise InputError(f"FlightLog.{f.name}: expected {n} rows, got {a.shape[0]}")
            want = 3 if f.name in _VEC3 else 4 if f.name == "forces" else None
            if want is not None and a.shape != (n, want):
                raise InputError(f"FlightLog.{f.name}: expected shape ({n}, {want}), got {a.shape}")

    def __len__(self) -> int:
        return int(np.asarray(self.t).shape[0])

    @property
    def duration(self) -> float:
        """Simulated time covered [s]."""
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def tick_rows(self) -> np.ndarray:
        """Index of one row per tick (the first row of each tick), shape (n_ticks,)."""
        _, first = np.unique(self.tick, return_index=True)
        return first

    def meta(self) -> dict[str, Any]:
        """The scalar fields as a JSON-serialisable dict."""
        out: dict[str, Any] = {}
        for name in _META:
            v = getattr(self, name)
            out[name] = v if isinstance(v, str) else bool(v) if isinstance(v, bool) else float(v)
        return out

    # ------------------------------------------------------------------ tables
    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns (vectors split into ``_x/_y/_z``, forces into ``f1..f4``)."""
        cols: dict[str, np.ndarray] = {"t": np.asarray(self.t), "tick": np.asarray(self.tick)}
        for name in _VEC3:
            a = np.asarray(getattr(self, name))
            for i, ax in enumerate(_AXES):
                cols[f"{name}_{ax}"] = a[:, i]
        cols["target_is_velocity"] = np.asarray(self.target_is_velocity)
        cols["status"] = np.asarray(self.status)
        for name in ("intervention", "solve_us", "clearance", "ttc"):
            cols[name] = np.asarray(getattr(self, name))
        cols["override"] = np.asarray(self.override)
        for i in range(4):
            cols[f"f{i + 1}"] = np.asarray(self.forces)[:, i]
        return cols

    def to_pandas(self) -> Any:
        """The columns of :meth:`columns` as a ``pandas.DataFrame`` (one row per sample)."""
        import pandas as pd

        df = pd.DataFrame(self.columns())
        df.attrs.update(self.meta())
        return df

    @classmethod
    def _from_columns(cls, cols: dict[str, np.ndarray], meta: dict[str, Any]) -> FlightLog:
        kw: dict[str, Any] = {
            "t": np.asarray(cols["t"], dtype=float),
            "tick": np.asarray(cols["tick"], dtype=int),
        }
        for name in _VEC3:
            kw[name] = np.column_stack([np.asarray(cols[f"{name}_{ax}"], float) for ax in _AXES])
        kw["target_is_velocity"] = np.asarray(cols["target_is_velocity"], dtype=bool)
        status = np.asarray(cols["status"], dtype=object)
        kw["status"] = np.array(["" if s is None or s != s else str(s) for s in status], dtype=str)
        for name in ("intervention", "solve_us", "clearance"):
            kw[name] = np.asarray(cols[name], dtype=float)
        if "ttc" in cols:  # logs written before the column existed have none
            kw["ttc"] = np.asarray(cols["ttc"], dtype=float)
        kw["override"] = np.asarray(cols["override"], dtype=bool)
        kw["forces"] = np.column_stack([np.asarray(cols[f"f{i + 1}"], float) for i in range(4)])
        for name in _META:
            if name in meta:
                kw[name] = meta[name]
        return cls(**kw)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the log to ``.npz`` or ``.csv`` (chosen by the suffix).

        The CSV starts with one comment line ``# safefly-flightlog {json meta}``.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            cols = self.columns()
            cols["status"] = np.asarray(self.status, dtype=str)
            np.savez_compressed(path, __meta__=np.array(json.dumps(self.meta())), **cols)
        elif suffix == ".csv":
            df = self.to_pandas()
            with path.open("w", encoding="utf-8", newline="") as fh:
                fh.write("# safefly-flightlog " + json.dumps(self.meta()) + "\n")
                df.to_csv(fh, index=False, float_format="%.17g")
        else:
            raise InputError(f"FlightLog.save: {path}: expected a .npz or .csv file name")
        return path

    @classmethod
    def load(cls, path: str | Path) -> FlightLog:
        """Read a log written by :meth:`save` (``.npz`` or ``.csv``)."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"FlightLog.load: {path}: no such file")
        suffix = path.suffix.lower()
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["__meta__"]))
                cols = {k: data[k] for k in data.files if k != "__meta__"}
            return cls._from_columns(cols, meta)
        if suffix == ".csv":
            import pandas as pd

            with path.open(encoding="utf-8") as fh:
                first = fh.readline()
                prefix = "# safefly-flightlog "
                if not first.startswith(prefix):
                    raise InputError(f"FlightLog.load: {path}: not a safefly flight log")
                meta = json.loads(first[len(prefix) :])
                df = pd.read_csv(fh, dtype={"status": str})
            cols = {c: df[c].to_numpy() for c in df.columns}
            return cls._from_columns(cols, meta)
        raise InputError(f"FlightLog.load: {path}: expected a .npz or .csv file")
