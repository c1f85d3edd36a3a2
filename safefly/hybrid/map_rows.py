"""The known map's rows for the hybrid's radar filter.

With bearings the hybrid hands its filter a scan without the detections the known map
explains (:func:`~safefly.hybrid.local_map.mask_known`): mapped surfaces are the global
cascade's job. The filter may still change the cascade's command (a blocked or faulty
sensor, an unmapped object), and what it changes it to must keep the mapped surfaces'
limits too. :class:`KnownMapRows` gives the filter the cascade's own level-1 map rows,
``−n·v ≤ v_ok(c)`` per mapped primitive within the cascade's influence distance (``n`` the
unit normal away from it, ``c`` the body clearance, ``v_ok`` of
:func:`~safefly.hybrid.global_hqp.approach_limit`), as hard rows: the rows of the
cascade's solve of the same tick (:meth:`~safefly.hybrid.global_hqp.GlobalHQP.map_rows`),
so they are computed once.
"""

from __future__ import annotations

import numpy as np

from safefly.constraints.base import Constraint, FilterTick
from safefly.constraints.rows import RowBlock
from safefly.hybrid.global_hqp import GlobalHQP


class KnownMapRows(Constraint):
    """The map rows of ``hqp``'s solve of this tick (the hybrid solves it first).

    Parameters
    ----------
    hqp : GlobalHQP
        The hybrid's global cascade.
    """

    kind = "map"

    def __init__(self, hqp: GlobalHQP) -> None:
        self.hqp = hqp
        self.m = hqp.m_map
        self._sensor = np.full(self.m, -1)
        self._lb = np.full(self.m, -np.inf)

    def rows(self, tick: FilterTick) -> RowBlock:
        """The cascade's rows ``−n·v ≤ v_ok`` at this tick's position."""
        A, ub = self.hqp.map_rows()
        return RowBlock(self.kind, A, self._lb, ub, self._sensor)
