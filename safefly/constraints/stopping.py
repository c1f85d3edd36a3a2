"""Stopping speed: the fastest approach that still stops before the safety margin."""

from __future__ import annotations

import numpy as np


def stopping_speed(
    d: np.ndarray | float, d_safe: float, radius: float, a_brake: float, t_delay: float
) -> np.ndarray:
    """Largest approach speed ``v`` with ``v·t_delay + v²/(2·a_brake) = d − d_safe − radius``.

    Parameters
    ----------
    d : float or ndarray, shape (k,)
        Range from the drone's centre to the obstacle [m] (``inf`` = nothing seen).
    d_safe : float
        Clearance to keep [m].
    radius : float
        Body radius [m].
    a_brake : float
        Deceleration the vehicle can be trusted to achieve [m/s²], > 0.
    t_delay : float
        Reaction time before braking starts (sensor period + control lag) [s], ≥ 0.

    Returns
    -------
    ndarray
        ``v_stop`` [m/s], same shape as ``d``; 0 where ``d ≤ d_safe + radius``, ``inf``
        where ``d`` is ``inf``.

    Notes
    -----
    Closed form of the quadratic: ``v = −a·t + sqrt((a·t)² + 2·a·D)`` with
    ``D = max(d − d_safe − radius, 0)``.
    """
    D = np.array(d, dtype=float)  # a copy, worked on in place
    D -= d_safe + radius
    np.maximum(D, 0.0, out=D)
    at = a_brake * t_delay
    D *= 2.0 * a_brake
    D += at * at
    np.sqrt(D, out=D)
    D -= at  # inf stays inf
    np.maximum(D, 0.0, out=D)
    return D if D.ndim else D[()]
