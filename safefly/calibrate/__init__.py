"""Calibration from flight logs: a vehicle's velocity response and the filter values for it.

* :mod:`~safefly.calibrate.logs` — PX4 ULog, ArduPilot DataFlash and safefly logs → per-axis
  set-point and estimate;
* :mod:`~safefly.calibrate.response` — the response model and its fit;
* :mod:`~safefly.calibrate.recommend` — ``a_brake`` / ``t_delay`` for a fitted vehicle;
* :mod:`~safefly.calibrate.synthetic` — logs of a known vehicle (tests, examples);
* :mod:`~safefly.calibrate.pipeline` — :func:`calibrate` (all of the above) and its text report;
* :mod:`~safefly.calibrate.cli` — ``safefly calibrate LOG``.
"""

from safefly.calibrate.pipeline import Calibration, calibrate, report
from safefly.calibrate.recommend import Recommendation, recommend
from safefly.calibrate.response import AxisData, ResponseFit, fit_response

__all__ = [
    "AxisData",
    "Calibration",
    "Recommendation",
    "ResponseFit",
    "calibrate",
    "fit_response",
    "recommend",
    "report",
]
