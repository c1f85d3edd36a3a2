"""The sensor fault model's standard flights (``docs/safety.md``).

:data:`FAULT_CLASSES` names each fault class the filter is built for, at the rate it is
built for, as ``[radar]`` and ``[filter]`` keys; :func:`push_scenario` is full stick at a
wall, a valve or a wire with one of them. ``tests/test_sensor_faults.py`` flies them and
``benchmarks/sensor_faults.py`` tabulates them.
"""

from __future__ import annotations

from typing import Any

from safefly.scenarios.loader import parse_scenario

#: Fault class → (``[radar]`` keys, ``[filter]`` keys).
FAULT_CLASSES: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "misses 60 %": ({"p_miss": 0.6}, {}),
    "bursts of 15 misses": ({"p_burst": 0.05, "burst_len": 15}, {}),
    "outliers 20 %, 3 m": ({"p_outlier": 0.2, "outlier_magnitude": 3.0}, {}),
    "1 s dropouts of a sensor": ({"p_dropout": 0.05, "dropout_s": 1.0}, {}),
    "1 s dropouts of the radar": ({"p_dropout": 0.03, "dropout_s": 1.0, "dropout_all": True}, {}),
    "noise 0.1 m (declared)": ({"noise_std": 0.1}, {"noise_std": 0.1}),
}

#: Obstacle → its ``[[obstacles]]`` (the wall is the tank's own at x = 20 m).
PUSH_OBSTACLES: dict[str, list[dict[str, Any]]] = {
    "wall": [],
    "valve": [{"type": "cylinder", "center": [12.8, 10.0], "radius": 0.8, "z": [0.0, 20.0]}],
    "wire": [
        {"type": "segment", "a": [12.0, 10.0, 0.0], "b": [12.0, 10.0, 20.0], "radius": 0.0025}
    ],
}

#: Surface distance at the start [m]; a burst before the first sighting needs room to stop.
PUSH_AHEAD = {"bursts of 15 misses": 4.5}


def push_scenario(
    fault: str | None,
    obstacle: str,
    mode: str,
    filter_keys: dict[str, Any] | None = None,
    radar_keys: dict[str, Any] | None = None,
) -> Any:
    """Full stick (3 m/s along +x) at ``obstacle`` with ``fault``, in radar ``mode``.

    The obstacle's surface starts 7 m ahead (:data:`PUSH_AHEAD` otherwise), the drone in
    a 20 m tank with up/down sensors, ``d_safe`` 1 m, 6.5 s of flight. ``fault`` None
    flies a perfect radar; ``filter_keys`` and ``radar_keys`` add to the class's keys.
    """
    radar, filt = FAULT_CLASSES[fault] if fault is not None else ({}, {})
    radar = {**radar, **(radar_keys or {})}
    ahead = PUSH_AHEAD.get(fault or "", 7.0)
    start = [20.0 - ahead if obstacle == "wall" else 12.0 - ahead, 10.0, 10.0]
    data = {
        "name": f"{fault}: {obstacle}, {mode}",
        "duration": 6.5,
        "algorithm": "safefly",
        "tank": {"size": [20.0, 20.0, 20.0]},
        "obstacles": [dict(o, known=False) for o in PUSH_OBSTACLES[obstacle]],
        "drone": {"start": start, "yaw": 0.0},
        "radar": {"mode": mode, "up_down": True, "seed": 3, **radar},
        "filter": {"d_safe": 1.0, **filt, **(filter_keys or {})},
        "pilot": {"commands": [{"t": 0.0, "v": [3.0, 0.0, 0.0]}]},
    }
    return parse_scenario(data, "safefly.scenarios.faults")
