"""Blind zones: which directions the array sees, and rows that keep the command out of the rest.

A sensor's field of view is the pyramid of :mod:`safefly.radar.scan` (four planar faces
through the drone's centre, outward normals ``n_f``: a direction ``d`` is inside iff
``n_f·d ≤ 0`` for all four). Directions inside no sensor's pyramid are *blind*: with six
±15° sectors alone everything steeper than 15° is blind; with up/down sensors the bands
between 15° and their cones are.

A command pointing into a blind direction would move the drone through space no sensor
covers, so the filter keeps it out. The covered set is a union of pyramids and not
convex; the filter uses one convex part of it each tick, the *home* sensor's:

* the home sensor is the one whose pyramid holds (or is nearest to) the pilot's
  command, in the body frame;
* its rows are the faces of the home pyramid that border blind space (the faces shared
  with a neighbouring sensor are left out, so a slide may continue into the neighbour);
  with ``u_f`` the world-frame normal, each row is ``u_f·v ≤ 0``;
* :class:`Coverage` checks, on a dense set of directions, that every direction meeting
  a sensor's rows is covered; where it is not, it adds that pyramid's remaining faces
  (at worst the rows are the whole pyramid, which is covered).

For the six-sector band (optionally with up/down) a horizontal sector's rows are its
top and bottom faces, ``|v_z| ≤ tan(15°)·(b·v_h)`` with ``b`` its boresight: every
velocity meeting them points into the band; an up or down sensor's rows are its four
faces.

A command that points into a blind direction ``û`` adds the row ``û·v ≤ 0``: the drone
does not move towards space no sensor covers along the direction the pilot points at
(where, in a tank, the pilot has seen something), it may only slide across or back off.

The rows pass through the origin, so stopping always meets them. A zero command keeps
the previous tick's home sensor.

A direction counts as covered when a sensor saw it at any attitude of the last two seconds
(:class:`~safefly.filter.core.SafetyFilter` keeps those attitudes): a multirotor pitches
by the acceleration it flies with (17° at 3 m/s²), which tips a ±15° band off the
horizon while it speeds up or brakes, although the band saw that horizon a moment
before. The home rows then use the attitude at which the home sensor held the command.
"""

from __future__ import annotations

import math

import numpy as np

from safefly.constraints.cone import sensor_frame
from safefly.constraints.rows import check_row_outputs
from safefly.jit import jit, kernel_array
from safefly.radar.scan import SensorSpec

#: Directions tested for coverage (a Fibonacci sphere; spacing about 2.5°).
N_DIRECTIONS = 6000
#: Another sensor becomes home when it holds the command deeper by this much
#: (sine of the angle to the nearest face, about 6°).
HOME_HYSTERESIS = 0.1
#: A direction within this of a face counts as inside it (numerical tolerance).
_FACE_TOL = 1e-9


def face_normals(sensor: SensorSpec, shrink: np.ndarray | None = None) -> np.ndarray:
    """Outward unit normals of the sensor's four pyramid faces (body frame), shape (4, 3).

    Order: ``+y``, ``−y`` (width), ``+z``, ``−z`` (height) of :func:`sensor_frame`.
    ``shrink`` (4,) [rad] turns each face inward by that angle (at most its half-angle).
    """
    F = sensor_frame(sensor.boresight)
    half = np.array([sensor.half_width] * 2 + [sensor.half_height] * 2)
    if shrink is not None:
        half = half - np.minimum(shrink, half)
    ta = np.tan(half[:2])
    tb = np.tan(half[2:])
    local = np.array(
        [[-ta[0], 1.0, 0.0], [-ta[1], -1.0, 0.0], [-tb[0], 0.0, 1.0], [-tb[1], 0.0, -1.0]]
    )
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    return local @ F.T


def sample_grid(sensor: SensorSpec, n_az: int = 9, n_el: int = 5) -> tuple[np.ndarray, float]:
    """Unit directions on an ``n_az × n_el`` grid over the pyramid (edges and corners
    included), and their spacing.

    Returns
    -------
    dirs : ndarray, shape (n_az·n_el, 3)
        Body frame.
    angle : float
        Every direction of the pyramid is within this of a sample [rad] (an upper bound:
        half the diagonal of a grid cell).
    """
    F = sensor_frame(sensor.boresight)
    ta, tb = math.tan(sensor.half_width), math.tan(sensor.half_height)
    ys, zs = np.linspace(-1.0, 1.0, n_az), np.linspace(-1.0, 1.0, n_el)
    local = np.array([[1.0, y * ta, z * tb] for y in ys for z in zs])
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    step_a = 2.0 * sensor.half_width / (n_az - 1)
    step_b = 2.0 * sensor.half_height / (n_el - 1)
    return local @ F.T, math.hypot(step_a, step_b) / 2.0


def sphere_directions(n: int = N_DIRECTIONS) -> np.ndarray:
    """``n`` nearly uniform unit vectors (Fibonacci sphere), shape (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    rho = np.sqrt(1.0 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


class Coverage:
    """The array's blind directions and each sensor's blind-zone rows (body frame).

    Parameters
    ----------
    sensors : sequence of SensorSpec
        The array (n sensors).
    margin : float
        Each row is its face turned inward by this angle [rad] (at most the face's
        half-angle), so the command keeps this far from blind directions.
    n_directions : int
        Directions sampled on the sphere for the coverage tests.

    Attributes
    ----------
    normals : ndarray, shape (n, 4, 3)
        Outward face normals of each pyramid (body frame).
    covered : ndarray of bool, shape (n_directions,)
        Which sample directions some sensor sees.
    blind : bool
        Some direction is blind.
    rows : ndarray, shape (n, 4, 3)
        Per sensor its blind-zone rows (body frame; unused slots are zero rows).
    active : ndarray of bool, shape (n, 4)
        Which of the four slots hold a row.
    """

    slots = 5
    """Rows per tick: the home sensor's four face slots and the pilot's blind direction."""

    def __init__(
        self,
        sensors: tuple[SensorSpec, ...],
        margin: float = 0.0,
        n_directions: int = N_DIRECTIONS,
    ) -> None:
        self.normals = np.array([face_normals(s) for s in sensors])
        dirs = sphere_directions(n_directions)
        n = len(sensors)
        side = (dirs @ self.normals.reshape(-1, 3).T).reshape(len(dirs), n, 4)
        self.covered = (side <= _FACE_TOL).all(axis=2).any(axis=1)
        self.blind = not bool(self.covered.all())
        self.active = np.zeros((n, 4), dtype=bool)
        if self.blind:
            blind_dirs = dirs[~self.covered]
            for k in range(n):
                self.active[k] = self._faces(blind_dirs, k)
        turned = np.array(
            [
                face_normals(s, np.where(a, margin, 0.0))
                for s, a in zip(sensors, self.active, strict=True)
            ]
        ).reshape(n, 4, 3)
        self.rows = np.where(self.active[:, :, None], turned, 0.0)

    def _faces(self, blind_dirs: np.ndarray, k: int) -> np.ndarray:
        """Faces of sensor ``k`` whose half-spaces keep every blind direction out."""
        b_side = blind_dirs @ self.normals[k].T  # (b, 4)
        inner = b_side <= _FACE_TOL
        # a face borders blind space when it alone keeps some blind direction out
        alone = (~inner).sum(axis=1) == 1
        faces = (~inner & alone[:, None]).any(axis=0)
        while not faces.all():
            meets = inner[:, faces].all(axis=1)
            if not meets.any():
                break
            # add the face that keeps the most of the offending blind directions out
            rest = np.flatnonzero(~faces)
            faces[rest[int(np.argmax((~inner[meets][:, rest]).sum(axis=0)))]] = True
        return faces

    def fill(
        self,
        d: np.ndarray,
        attitudes: np.ndarray,
        home: int,
        home_att: int,
        stop_blind: bool,
        A: np.ndarray,
        ub: np.ndarray,
        row: int,
    ) -> tuple[int, int]:
        """Write the home sensor's rows for the command ``d`` into ``A[row : row + 5, :3]``
        and ``ub[row : row + 5]`` (the per-tick hot path; see the module doc).

        Parameters
        ----------
        d : ndarray, shape (3,)
            Command (world frame) [m/s]; below 1e-6 m/s the home stays.
        attitudes : ndarray, shape (r, 3, 3)
            Remembered body-to-world rotations (r ≥ 1).
        home, home_att : int
            The previous home sensor and the index of its attitude.
        stop_blind : bool
            A command outside every pyramid also gets ``û·v ≤ 0``.
        A : ndarray, shape (m, ≥ 3)
            C-contiguous rows matrix; the rows go into its first three columns.
        ub : ndarray, shape (m,)
            Their upper bounds [m/s]: 0 on the home's faces that border blind space and
            on the stop row, ``inf`` on the others.

        Returns
        -------
        home_att, home : int
            The new home's attitude index and sensor.
        """
        check_row_outputs(A, ub, row, self.slots, "blind-zone")
        return _fill(
            kernel_array(d),
            attitudes,
            self.normals,
            self.rows,
            self.active,
            home,
            home_att,
            HOME_HYSTERESIS,
            stop_blind,
            A,
            ub,
            row,
        )

    def home(self, d: np.ndarray, attitudes: np.ndarray, previous: int) -> tuple[int, int, float]:
        """``(attitude, sensor, depth)``: the pyramid that holds the command most deeply.

        Parameters
        ----------
        d : ndarray, shape (3,)
            Unit command, world frame.
        attitudes : ndarray, shape (r, 3, 3)
            Remembered body-to-world rotations.
        previous : int
            The previous home sensor: kept (at its best attitude) unless another holds the
            command deeper by more than :data:`HOME_HYSTERESIS`, so the home does not flip
            as the body pitches.

        Returns
        -------
        attitude, sensor : int
            Index of the attitude and of the home sensor.
        depth : float
            How deep the command lies in the deepest pyramid at any attitude (the sine of
            the angle to its nearest face; negative: outside every pyramid).
        """
        return _home(
            kernel_array(d), kernel_array(attitudes), self.normals, previous, HOME_HYSTERESIS
        )


@jit
def _fill(
    d: np.ndarray,
    attitudes: np.ndarray,
    normals: np.ndarray,
    face_rows: np.ndarray,
    active: np.ndarray,
    home: int,
    home_att: int,
    hysteresis: float,
    stop_blind: bool,
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
) -> tuple[int, int]:
    """:meth:`Coverage.fill`, compiled: the home (:func:`_home` of the unit command; for
    a command below 1e-6 m/s the previous home at its attitude, or the newest), its four
    face rows ``face_rows[home]`` (body frame) turned to the world at the home's attitude
    into ``A[row : row + 4, :3]`` with ``ub = 0`` on the faces that border blind space
    (``active``) and ``inf`` on the others, and row ``row + 4``: ``û·v ≤ 0`` when
    ``stop_blind`` and the command lies outside every pyramid, else ``inf``. Returns
    ``(attitude, home)``."""
    speed = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    blind = False
    if speed > 1e-6:
        unit = d / speed
        home_att, home, deepest = _home(unit, attitudes, normals, home, hysteresis)
        blind = stop_blind and not deepest >= -1e-9
    else:
        unit = d
        home_att = min(home_att, attitudes.shape[0] - 1)
    R = attitudes[home_att]
    for f in range(4):
        for c in range(3):
            A[row + f, c] = (
                face_rows[home, f, 0] * R[c, 0]
                + face_rows[home, f, 1] * R[c, 1]
                + face_rows[home, f, 2] * R[c, 2]
            )
        ub[row + f] = 0.0 if active[home, f] else np.inf
    if blind:
        for c in range(3):
            A[row + 4, c] = unit[c]
        ub[row + 4] = 0.0
    else:
        ub[row + 4] = np.inf
    return home_att, home


@jit
def _home(
    d: np.ndarray, attitudes: np.ndarray, normals: np.ndarray, previous: int, hysteresis: float
) -> tuple[int, int, float]:
    """:meth:`Coverage.home`, compiled: depth of ``d`` in pyramid ``s`` at attitude ``j``
    is ``−max_f normals[s, f]·(R_jᵀ d)``; the first deepest (attitude-major) wins ties."""
    best_j, best_s, best = 0, 0, -np.inf
    prev_j, prev = 0, -np.inf
    for j in range(attitudes.shape[0]):
        R = attitudes[j]
        bx = R[0, 0] * d[0] + R[1, 0] * d[1] + R[2, 0] * d[2]
        by = R[0, 1] * d[0] + R[1, 1] * d[1] + R[2, 1] * d[2]
        bz = R[0, 2] * d[0] + R[1, 2] * d[1] + R[2, 2] * d[2]
        for s in range(normals.shape[0]):
            side = -np.inf
            for f in range(4):
                n = normals[s, f]
                side = max(side, n[0] * bx + n[1] * by + n[2] * bz)
            depth = -side
            if depth > best:
                best_j, best_s, best = j, s, depth
            if s == previous and depth > prev:
                prev_j, prev = j, depth
    if prev >= best - hysteresis:
        return prev_j, previous, best
    return best_j, best_s, best
