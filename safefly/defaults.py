"""The defaults every layer shares: the drone's size, the clearance, the speed box and the
braking model (SI units).

Each number has its one home here; configuration classes take their defaults from these
names. Two braking laws are gentler than the filter's on purpose and are named apart:
:data:`MAP_A_BRAKE` (the global layer's rows on the known map) and :data:`PID_A_BRAKE`
with :data:`PID_T_LAG` (the thesis' PID wall override).
"""

from __future__ import annotations

RADIUS = 0.3
"""Radius of the sphere around the drone's centre that clearance is measured from [m]."""

D_SAFE = 1.0
"""Clearance to keep between the body and any surface [m]."""

V_MAX = 3.0
"""Speed limit per world axis [m/s] (the thesis' 3 m/s)."""

A_BRAKE = 3.0
"""Deceleration the safety filter relies on for stopping [m/s²]: the reference filter's
velocity-mode acceleration limit, so the vehicle is never asked to brake harder than it
will (``safefly.calibrate.braking`` measures it)."""

T_DELAY = 1.0
"""Reaction delay before braking starts, radar period + control lag [s] (measured on the
simulated vehicle by ``safefly.calibrate.braking``)."""

MAP_A_BRAKE = 1.5
"""Deceleration of the global layer's map rows [m/s²]: half of :data:`A_BRAKE`, so the
layer that drives the drone at cruise speed along mapped walls slows down before the
radar filter has to brake (``docs/hybrid.md``)."""

PID_A_BRAKE = 1.5
"""Deceleration the thesis' PID wall override assumes in velocity mode [m/s²]."""

PID_T_LAG = 1.5
"""Lag of the reference filter + position loop that the PID wall override's velocity limit
allows for [s] (the thesis' override, with its own numbers)."""
