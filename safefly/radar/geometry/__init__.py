"""Exact range from a sensor apex to convex obstacles inside a pyramid field of view.

Method
------
Every sensor's field of view is a convex polyhedral cone ``C = {x : a_j·x <= 0,
j = 1..4}`` (apex at the drone's centre, the origin of all coordinates here),
clipped at ``max_range``. For a convex obstacle ``K`` the range is
``min ‖x‖ over x in K ∩ C``; the minimiser ``x*`` is unique and is one of

* **A** the nearest point of ``K`` to the apex, if it lies in ``C``;
* **B_j** the nearest point of ``K ∩ P_j`` (``P_j`` the plane of face ``j``), if
  it lies in ``C`` (then it lies in the face's wedge);
* **C_k** the first point of ``K`` on the edge ray ``k``.

(If ``x*`` is interior to ``C`` it is the unconstrained nearest point of ``K``; if
it is in the relative interior of a face it is a local, hence global, minimiser
over the convex set ``K ∩ P_j``; otherwise it is on an edge ray.) Every
candidate is a point of ``K ∩ C``, so the smallest valid candidate is exact, and
when ``A`` lies in ``C`` it is the answer.

Per primitive type three exact sub-queries are needed: nearest point, nearest
point in a plane through the apex, and ray entry. All are closed form except
the in-plane query for cylinders and capsules, a convex one-dimensional problem
(over the cylinder's height / the capsule's axis parameter) solved by the
safeguarded Newton iteration of :func:`~safefly.radar.geometry.pairs.newton_min`.

Modules, one per primitive: :mod:`.cones` (the pyramids), :mod:`.pairs` (the
per-pair driver, the cone test, the Newton solve, the compiler settings),
:mod:`.halfspace` (tank walls), :mod:`.box`, :mod:`.cylinder`, :mod:`.capsule`.

Pruning (exact, it never changes a result)
------------------------------------------
* **Support test.** ``K ∩ C ∩ B(max_range)`` is empty if, for some face ``j``,
  ``min a_j·x`` over a convex superset of ``K ∩ B(max_range)`` is ``> 0`` (the
  obstacle lies entirely outside that face's half-space). The superset is the
  cylinder cut to ``|z| <= max_range``, the capsule with its axis cut to the
  part within ``max_range + r`` of the apex, the box cut to the cube
  ``[-max_range, max_range]³``; its support function is closed form. Such
  (primitive, sensor) pairs get ``inf`` without further work.
* **Active faces only.** If ``A`` is not in ``C`` and ``x*`` lies in the relative
  interior of face ``j``, then ``a_j·A > 0``: otherwise moving from ``x*``
  towards ``A`` stays in ``K`` (convexity) and in ``C`` (no other face is
  active) and shortens ``‖x‖``. So ``B_j`` is computed only for faces with
  ``a_j·A > 0``.
* **Running bound (``bound=``).** Every candidate is at least ``|A|`` away, so
  in range/boolean scans a pair whose ``|A|`` is not below the range already
  realised for that sensor (by walls, earlier primitive types or earlier pairs)
  cannot lower the sensor's minimum and is skipped; the per-sensor minimum stays
  exact, per-primitive values are then not complete. Targets scans pass the k
  smallest ranges of other primitives: a pair whose ``|A|`` is above the k-th of
  them has k primitives strictly nearer and is skipped; the k nearest (values,
  points, and their order under a stable sort, ties included) stay exact.

Cost: at the sizes of a scan (a few primitives within range, 6–8 sensors) Python
and numpy call overhead, not arithmetic, would dominate, so the work is compiled
with numba. Each primitive module has one kernel that loops over its (primitive,
sensor) pairs (nearest point, support test, then :func:`~.pairs.solve_pairs` with the
module's scalar edge-ray and in-plane kernels); the walls are one closed-form
kernel. The public range functions below hand their arrays to these kernels, and
:class:`~safefly.radar.array.RadarArray` calls them from its own compiled scan.
Compiling them costs seconds once; the machine code is cached for the next process
(:mod:`safefly.jit`, which also clears the caches after an edit of any compiled module,
:mod:`.pairs` included, whose kernels the others inline). The range functions load
on first use, so importing the pyramids (as the onboard filter does) does not load
the radar's kernels.

All range functions take ``m`` primitives of one type and ``S`` sensors; they
return distances ``(m, S)`` [m] (``inf`` where ``K ∩ C`` is empty or, for the
pruned pairs, beyond ``max_range``) and the minimising points ``(m, S, 3)`` in
the apex-centred world frame (zeros where the distance is inf).
"""

from importlib import import_module
from typing import Any

from safefly.radar.geometry.cones import Pyramids, build_pyramids, sensor_axes

_COMPILED = {
    "box_ranges": "box",
    "cylinder_ranges": "cylinder",
    "halfspace_ranges": "halfspace",
    "segment_ranges": "capsule",
}
"""The range functions, loaded (with their compiled kernels) on first use so that the
onboard users of the pyramids do not load them."""


def __getattr__(name: str) -> Any:
    if name in _COMPILED:
        return getattr(import_module(f"safefly.radar.geometry.{_COMPILED[name]}"), name)
    raise AttributeError(f"module 'safefly.radar.geometry' has no attribute {name!r}")


__all__ = [
    "Pyramids",
    "box_ranges",
    "build_pyramids",
    "cylinder_ranges",
    "halfspace_ranges",
    "segment_ranges",
    "sensor_axes",
]
