"""The known map's rows for the hybrid's radar filter.

With bearings the hybrid hands its filter a scan without the detections the known map
explains (:func:`~safefly.hybrid.local_map.mask_known`): mapped surfaces are the global
cascade's job. The filter may still change the cascade's command (a blocked or faulty
sensor, an unmapped object), and what it changes it to must keep the mapped surfaces'
limits too. :class:`KnownMapRows` gives the filter the cascade's own level-1 map rows,
``−n·v ≤ v_ok(c)`` per mapped primitive within the cascade's influence distance (``n`` the
unit normal away from it, ``c`` the body clearance, ``v_ok`` of
:func:`~safefly.hybrid.global_hqp.approach_limit`), as hard rows.
"""

from __future__ import annotations

import numpy as np

from safefly.constraints.base import Constraint, FilterTick
from safefly.constraints.rows import RowBlock
from safefly.hybrid.global_hqp import GlobalHQP, approach_limit


class KnownMapRows(Constraint):
    """The map rows of ``hqp`` at the vehicle's position (``+inf`` without a state).

    Parameters
    ----------
    hqp : GlobalHQP
        The hybrid's global cascade (its map and configuration).
    """

    kind = "map"

    def __init__(self, hqp: GlobalHQP) -> None:
        self.hqp = hqp
        self.m = hqp.m_obst - hqp.config.n_points  # tank faces and mapped primitives
        self._sensor = np.full(self.m, -1)
        self._lb = np.full(self.m, -np.inf)

    def rows(self, tick: FilterTick) -> RowBlock:
        """Rows ``−n·v ≤ v_ok`` for the primitives within the influence distance."""
        ub = np.full(self.m, np.inf)
        A = np.zeros((self.m, 3))
        A[:, 0] = 1.0
        if tick.state is not None:
            c, n = self.hqp.clearances(np.asarray(tick.state.position, dtype=float))
            c, n = c[: self.m], n[: self.m]
            use = c < self.hqp.config.influence
            A[use] = -n[use]
            ub[use] = approach_limit(c[use], self.hqp.config)
        return RowBlock(self.kind, A, self._lb, ub, self._sensor)
