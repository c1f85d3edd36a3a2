"""safefly.mavlink: frames, sticks, range messages, the bridge's logic, real MAVLink bytes."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from pymavlink.dialects.v20 import common as mavlink2

from safefly.mavlink import Bridge, BridgeConfig, StickConfig
from safefly.mavlink.frames import (
    euler_ned_to_rotation,
    flip,
    ned_to_world,
    quaternion_to_rotation,
    rotation_to_euler_ned,
    world_to_ned,
    world_yaw,
)
from safefly.mavlink.link import VELOCITY_YAW_RATE_MASK, Link
from safefly.mavlink.ranges import (
    UINT16_MAX,
    decode_obstacle_distance,
    encode_ranges,
    used_bins,
)
from safefly.mavlink.sticks import sticks_to_velocity, velocity_to_sticks

ENCODER = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def wire(msg):
    """``msg`` packed to MAVLink 2 bytes and parsed back (what a receiver gets)."""
    data = msg.pack(ENCODER)
    parser = mavlink2.MAVLink(None)
    out = parser.parse_buffer(data)
    assert out is not None and len(out) == 1
    return out[0]


# ---------------------------------------------------------------------- frames


def test_ned_positions_and_vectors_map_to_z_up_world():
    origin = np.array([2.0, 3.0, 4.0])
    p = ned_to_world([1.0, 2.0, -5.0], origin)
    np.testing.assert_allclose(p, [3.0, 1.0, 9.0])  # north = +x, east = -y, up = +z
    np.testing.assert_allclose(world_to_ned(p, origin), [1.0, 2.0, -5.0])
    np.testing.assert_allclose(flip([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])


def test_attitude_heading_east_faces_world_minus_y():
    r = euler_ned_to_rotation(0.0, 0.0, math.pi / 2)  # nose east
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-12)
    assert world_yaw(r) == pytest.approx(-math.pi / 2)
    # pitch up (NED pitch > 0) lifts the nose: body x gains +z in the world
    r = euler_ned_to_rotation(0.0, 0.2, 0.0)
    assert (r @ [1.0, 0.0, 0.0])[2] == pytest.approx(math.sin(0.2))
    # roll right (NED roll > 0) lowers the right side: body left (+y) rises
    r = euler_ned_to_rotation(0.3, 0.0, 0.0)
    assert (r @ [0.0, 1.0, 0.0])[2] == pytest.approx(math.sin(0.3))


def test_euler_quaternion_and_inverse_agree():
    rng = np.random.default_rng(0)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)
        r = euler_ned_to_rotation(roll, pitch, yaw)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(rotation_to_euler_ned(r), (roll, pitch, yaw), atol=1e-9)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        q = (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        )
        np.testing.assert_allclose(quaternion_to_rotation(q), r, atol=1e-12)


def test_sim_rotation_survives_attitude_encoding():
    from safefly.state import rotation_zxy

    rng = np.random.default_rng(1)
    for _ in range(20):
        r = rotation_zxy(rng.uniform(-0.6, 0.6, 3) * [1, 1, 5])
        np.testing.assert_allclose(euler_ned_to_rotation(*rotation_to_euler_ned(r)), r, atol=1e-9)


# ---------------------------------------------------------------------- sticks


def test_stick_scaling_deadband_and_yaw():
    cfg = StickConfig(speed=3.0, climb=1.0, yaw_rate=1.0, deadband=0.05)
    v, w = sticks_to_velocity(1000, 0, 500, 0, math.pi / 2, cfg)  # full forward, facing +y
    np.testing.assert_allclose(v, [0.0, 3.0, 0.0], atol=1e-12)
    assert w == 0.0
    v, _ = sticks_to_velocity(0, 1000, 500, 0, 0.0, cfg)  # full right = body -y
    np.testing.assert_allclose(v, [0.0, -3.0, 0.0], atol=1e-12)
    v, _ = sticks_to_velocity(49, -49, 520, 0, 0.0, cfg)  # inside the 5 % deadband
    np.testing.assert_allclose(v, 0.0)
    v, _ = sticks_to_velocity(525, 0, 1000, 0, 0.0, cfg)  # half past the deadband
    np.testing.assert_allclose(v, [1.5, 0.0, 1.0], atol=1e-12)
    v, _ = sticks_to_velocity(0, 0, 0, 0, 0.0, cfg)
    assert v[2] == pytest.approx(-1.0)
    _, w = sticks_to_velocity(0, 0, 500, 1000, 0.0, cfg)  # yaw right = clockwise
    assert w == pytest.approx(-1.0)


def test_velocity_to_sticks_inverts_within_rounding():
    cfg = StickConfig()
    rng = np.random.default_rng(2)
    for _ in range(50):
        yaw = rng.uniform(-3, 3)
        v = np.append(rng.uniform(-2.0, 2.0, 2), rng.uniform(-0.9, 0.9))
        rate = rng.uniform(-0.7, 0.7)
        back, w = sticks_to_velocity(*velocity_to_sticks(v, rate, yaw, cfg), yaw, cfg)
        np.testing.assert_allclose(back, v, atol=5e-3)
        assert w == pytest.approx(rate, abs=2e-3)


# ---------------------------------------------------------------------- range messages


def test_obstacle_distance_bins_geometry_and_special_values():
    d = [300] * 72
    d[1], d[2], d[3] = 501, UINT16_MAX, 0
    bins = decode_obstacle_distance(d, 5, 0.0, 0.0, 20, 500, 12)
    assert bins.azimuth.size == 72 and bins.width == pytest.approx(math.radians(5))
    assert bins.azimuth[0] == pytest.approx(0.0)
    assert bins.azimuth[18] == pytest.approx(-math.pi / 2)  # 90° clockwise = right = -y
    assert bins.ranges[0] == 3.0 and math.isinf(bins.ranges[1])
    assert math.isnan(bins.ranges[2]) and bins.ranges[3] == 0.0
    assert not bins.world_frame
    # increment_f wins over increment; negative runs counter-clockwise; offset
    b2 = decode_obstacle_distance(d, 5, -60.0, -30.0, 20, 500, 1)
    assert b2.azimuth.size == used_bins(60.0) == 6 and b2.world_frame
    np.testing.assert_allclose(np.degrees(b2.azimuth), [30, 90, 150, -150, -90, -30])


def test_encode_rounds_down_and_marks_unknown():
    out = encode_ranges(np.array([1.239, np.inf, np.nan, 7.0, 0.0]), 500)
    assert out[:5] == [123, 501, UINT16_MAX, 501, 0]
    assert out[5:] == [UINT16_MAX] * 67


# ---------------------------------------------------------------------- the bridge


def feed_pose(bridge: Bridge, now: float, yaw_ned: float = 0.0, v_ned=(0.0, 0.0, 0.0)):
    bridge.handle(wire(ENCODER.heartbeat_encode(2, 12, 129, 0, 4)), now)
    bridge.handle(wire(ENCODER.local_position_ned_encode(0, 1.0, 2.0, -3.0, *v_ned)), now)
    bridge.handle(wire(ENCODER.attitude_encode(0, 0.0, 0.0, yaw_ned, 0.0, 0.0, 0.0)), now)


def feed_bins(bridge: Bridge, now: float, distances, increment=5, frame=12):
    msg = ENCODER.obstacle_distance_encode(0, 3, distances, increment, 10, 500, 0.0, 0.0, frame)
    bridge.handle(wire(msg), now)


def feed_sticks(bridge: Bridge, now: float, x=0, y=0, z=500, r=0):
    bridge.handle(wire(ENCODER.manual_control_encode(1, x, y, z, r, 0)), now)


def test_bridge_pose_in_world_frame():
    b = Bridge(BridgeConfig(origin=(10.0, 10.0, 0.0)))
    feed_pose(b, 0.0, yaw_ned=math.pi / 2, v_ned=(0.5, 1.0, -0.2))
    st = b.state()
    np.testing.assert_allclose(st.position, [11.0, 8.0, 3.0])
    np.testing.assert_allclose(st.velocity, [0.5, -1.0, 0.2], atol=1e-6)
    assert st.yaw == pytest.approx(-math.pi / 2)
    assert b.vehicle == (1, 1)


def test_bridge_stops_on_missing_or_stale_data():
    cfg = BridgeConfig(pose_timeout=0.5, scan_timeout=0.5)
    b = Bridge(cfg)
    assert b.tick(0.0).status == "no_heartbeat"
    feed_pose(b, 0.0)
    assert b.tick(0.1).status == "no_scan"
    feed_bins(b, 0.1, [501] * 72)
    feed_sticks(b, 0.1, x=1000)
    cmd = b.tick(0.2)
    assert not cmd.stopped and cmd.velocity[0] > 0.4  # free space: the pilot flies forward
    feed_bins(b, 0.55, [501] * 72)
    cmd = b.tick(0.65)  # pose 0.65 s old
    assert cmd.status == "no_pose" and np.all(cmd.velocity == 0.0) and cmd.stopped
    feed_pose(b, 0.7)
    feed_sticks(b, 0.7, x=1000)
    assert not b.tick(0.75).stopped
    cmd = b.tick(1.1)  # scan 0.55 s old
    assert cmd.status == "no_scan" and np.all(cmd.velocity == 0.0)


def test_unknown_bins_are_faults_that_block_their_direction():
    b = Bridge(BridgeConfig(min_sector=math.radians(30)))
    feed_pose(b, 0.0)  # nose north = world +x
    d = [501] * 72
    for i in range(0, 6):  # bins 0..5 = the first 30° group: 0°…25° clockwise
        d[i] = UINT16_MAX
    feed_bins(b, 0.0, d)
    scan = b.scans.scan(0.0, b.state().rotation)
    assert scan.n == 12 and not scan.healthy[0] and scan.healthy[1:].all()
    feed_sticks(b, 0.0, x=1000)  # full forward, into the unknown group
    cmd = b.tick(0.05)
    assert cmd.sensor_fault
    assert cmd.velocity[0] < 0.05  # does not fly into the unknown
    feed_sticks(b, 0.1, x=-1000)  # backwards is free
    cmd = b.tick(0.15)
    assert cmd.velocity[0] < -0.4


def test_bridge_never_raises_on_garbage():
    b = Bridge()
    feed_pose(b, 0.0)
    bad = ENCODER.obstacle_distance_encode(0, 3, [100] * 72, 0, 10, 500, 0.0, 0.0, 12)
    b.handle(wire(bad), 0.0)  # zero increment
    bad = ENCODER.obstacle_distance_encode(0, 3, [100] * 72, 5, 10, 500, 0.0, 0.0, 7)
    b.handle(wire(bad), 0.0)  # unsupported frame
    b.handle(wire(ENCODER.attitude_encode(0, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0)), 0.0)
    assert b.rejected == 3
    assert b.tick(0.05).status == "no_scan"


def test_distance_sensors_up_and_down_join_the_scan():
    b = Bridge()
    feed_pose(b, 0.0)
    feed_bins(b, 0.0, [501] * 72)
    for ori, cm in ((24, 130), (25, 800)):
        msg = ENCODER.distance_sensor_encode(0, 10, 500, cm, 3, 0, ori, 255, 1.0, 1.0)
        b.handle(wire(msg), 0.0)
    scan = b.scans.scan(0.0, b.state().rotation)
    names = [s.name for s in scan.sensors]
    assert names[-2:] == ["up", "down"]
    assert scan.ranges[-2] == pytest.approx(1.3) and math.isinf(scan.ranges[-1])
    np.testing.assert_allclose(scan.sensors[-2].boresight, [0, 0, 1])
    assert scan.sensors[-2].half_width == pytest.approx(0.5)
    feed_sticks(b, 0.0, z=1000)  # full climb towards a ceiling 1.3 m away (d_safe 1 + r 0.3)
    assert b.tick(0.05).velocity[2] < 0.05


def test_world_frame_bins_turn_with_the_heading():
    b = Bridge()
    feed_pose(b, 0.0, yaw_ned=math.pi / 2)  # nose east = world -y
    d = [501] * 72
    d[18 - 3 : 18 + 3] = [150] * 6  # bins around 90° from north (east)
    feed_bins(b, 0.0, d, frame=1)
    feed_sticks(b, 0.0, x=1000)  # forward = east, where the obstacle is
    cmd = b.tick(0.05)
    assert cmd.velocity[1] > -0.3  # blocked
    feed_sticks(b, 0.1, x=-1000)
    assert b.tick(0.15).velocity[1] > 0.4


# ---------------------------------------------------------------------- real UDP


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct free UDP ports on 127.0.0.1 (all bound at once, so none repeats)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


def free_udp_port() -> int:
    return free_udp_ports(1)[0]


def receive(link: Link, kinds: set[str], want: int, timeout: float = 3.0) -> list:
    import time

    out: list = []
    end = time.monotonic() + timeout
    while len(out) < want and time.monotonic() < end:
        out.extend(m for m in link.poll(0.05) if m.get_type() in kinds)
    return out


def test_setpoint_bytes_over_udp():
    port = free_udp_port()
    vehicle = Link(f"udpin:127.0.0.1:{port}", 1, 1)
    companion = Link(f"udpout:127.0.0.1:{port}", 1, 191)
    try:
        companion.velocity_setpoint(np.array([1.0, 2.0, 0.5]), 0.3, (1, 1))
        (msg,) = receive(vehicle, {"SET_POSITION_TARGET_LOCAL_NED"}, 1)
        assert msg.type_mask == VELOCITY_YAW_RATE_MASK == 1479 and msg.coordinate_frame == 1
        np.testing.assert_allclose([msg.vx, msg.vy, msg.vz], [1.0, -2.0, -0.5])
        assert msg.yaw_rate == pytest.approx(-0.3)
    finally:
        companion.close()
        vehicle.close()


def test_obstacle_distance_round_trip_sitl_to_bridge_over_udp():
    """A simulated scan sent by sitl's encoder arrives in the bridge with the same per-bin
    distances (to the cm, rounded down); a dead sector arrives as a fault."""
    from safefly.mavlink.sitl import send_scan
    from safefly.radar import RadarArray, RadarFaults
    from safefly.scenarios import load_scenario
    from safefly.state import rotation_zxy

    sc = load_scenario("filter-valve")
    radar = RadarArray(sc.radar, RadarFaults(dead=(2,)), sc.world)
    rot = rotation_zxy(np.array([0.05, -0.03, 0.7]))
    scan = radar.scan(0.0, np.array([3.2, 9.1, 10.0]), rot)
    assert np.isfinite(scan.ranges).sum() >= 2  # something within range

    port = free_udp_port()
    companion = Link(f"udpin:127.0.0.1:{port}", 1, 191)
    vehicle = Link(f"udpout:127.0.0.1:{port}", 1, 1)
    bridge = Bridge()
    try:
        send_scan(vehicle, scan)
        msgs = receive(companion, {"OBSTACLE_DISTANCE", "DISTANCE_SENSOR"}, 3)
        for m in msgs:
            bridge.handle(m, 0.0)
    finally:
        vehicle.close()
        companion.close()
    got = bridge.scans.scan(0.0, rot)
    assert [s.name for s in got.sensors] == ["b0", "b1", "b2", "b3", "b4", "b5", "up", "down"]
    by_name = {s.name: i for i, s in enumerate(scan.sensors)}
    # bin k (k·60° clockwise) is sector s((6 - k) % 6 + 1)
    order = [by_name[f"s{(6 - k) % 6 + 1}"] for k in range(6)] + [by_name["up"], by_name["down"]]
    want = np.floor(scan.ranges[order] * 100.0 + 1e-9) / 100.0
    healthy = scan.healthy[order]
    assert not healthy.all()  # the dead sector is in there
    np.testing.assert_array_equal(got.healthy, healthy)
    np.testing.assert_array_equal(got.ranges[healthy], want[healthy])
    for i in range(8):  # same geometry as the simulated array
        src = scan.sensors[order[i]]
        np.testing.assert_allclose(got.sensors[i].boresight, src.boresight, atol=1e-9)
        assert got.sensors[i].half_width == pytest.approx(src.half_width)
    res = bridge.filter.filter(np.zeros(3), got)
    assert res.sensor_fault and res.fault_sensors == ("b4",)  # s3 → bin (6 - 2) % 6


def test_odometry_pose_with_body_velocity():
    b = Bridge()
    b.handle(wire(ENCODER.heartbeat_encode(2, 12, 129, 0, 4)), 0.0)
    yaw = math.pi / 2  # nose east
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    msg = ENCODER.odometry_encode(
        0, 1, 12, 1.0, 2.0, -3.0, q, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, [math.nan] * 21,
        [math.nan] * 21,
    )  # fmt: skip
    b.handle(wire(msg), 0.0)
    st = b.state()
    np.testing.assert_allclose(st.position, [1.0, -2.0, 3.0])
    np.testing.assert_allclose(st.velocity, [0.0, -1.0, 0.0], atol=1e-7)  # 1 m/s forward = east
    assert st.yaw == pytest.approx(-math.pi / 2)


def test_bridge_modules_import_no_simulation():
    """The bridge's own modules import nothing of safefly.sim, safefly.world, safefly.model
    (sitl, the simulator behind MAVLink, may)."""
    import ast
    from pathlib import Path

    import safefly.mavlink as pkg

    root = Path(pkg.__file__).parent
    for path in sorted(root.glob("*.py")):
        if path.name in ("sitl.py", "cli.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert not name.startswith(
                    ("safefly.sim", "safefly.world", "safefly.model", "safefly.mavlink.sitl")
                ), f"{path.name} imports {name}"


def test_a_quiet_distance_sensor_goes_stale_and_blocks():
    b = Bridge()
    up = ENCODER.distance_sensor_encode(0, 10, 500, 800, 3, 0, 24, 255, 1.0, 1.0)
    for k in range(8):  # 0.05 s apart; the up sensor stops after the first message
        now = 0.05 * k
        feed_pose(b, now)
        feed_bins(b, now, [501] * 72)
        if k == 0:
            b.handle(wire(up), now)
        feed_sticks(b, now, z=1000)  # full climb
    cmd = b.tick(0.35)  # the up reading is 0.35 s old > stale_timeout 0.25 s
    assert cmd.sensor_fault and cmd.velocity[2] < 0.05
    b.handle(wire(up), 0.36)
    feed_sticks(b, 0.36, z=1000)
    cmd = b.tick(0.4)
    assert not cmd.sensor_fault and cmd.velocity[2] > 0.3


def test_old_sticks_read_as_centred_and_altitude_is_held():
    b = Bridge()
    feed_pose(b, 0.0)  # NED z = -3: world z = 3
    feed_bins(b, 0.0, [501] * 72)
    feed_sticks(b, 0.0, x=1000)
    assert b.tick(0.05).pilot[0] == pytest.approx(3.0)
    feed_pose(b, 0.55)
    feed_bins(b, 0.55, [501] * 72)
    cmd = b.tick(0.6)  # sticks 0.6 s old > pilot_timeout 0.5 s
    np.testing.assert_allclose(cmd.pilot, 0.0)
    # vertical stick centred: the altitude of that moment is held
    feed_sticks(b, 0.6)
    b.tick(0.65)
    b.handle(wire(ENCODER.local_position_ned_encode(0, 1.0, 2.0, -2.8, 0, 0, 0)), 0.7)
    feed_sticks(b, 0.7)
    cmd = b.tick(0.75)  # 0.2 m below the held altitude: climbs back
    assert cmd.velocity[2] > 0.05


def test_run_bridge_takes_sticks_from_a_pilot_link_over_udp():
    """The network loop in-process: a fake vehicle and a joystick link on 127.0.0.1; the
    set-points the vehicle receives follow the joystick, never the vehicle link's sticks."""
    import threading
    import time

    from safefly.mavlink.runner import run_bridge

    port, pilot_port = free_udp_ports(2)
    out: dict = {}
    stop = threading.Event()
    thread = threading.Thread(
        target=lambda: out.setdefault(
            "summary",
            run_bridge(
                f"udpin:127.0.0.1:{port}",
                duration=20.0,
                pilot_url=f"udpin:127.0.0.1:{pilot_port}",
                stop=stop,
            ),
        )
    )
    thread.start()
    vehicle = Link(f"udpout:127.0.0.1:{port}", 1, 1)
    joystick = Link(f"udpout:127.0.0.1:{pilot_port}", 255, 190)
    sps = []
    try:
        end = time.monotonic() + 15.0  # bounded; ends as soon as 10 right-going set-points came
        while time.monotonic() < end and sum(m.vy > 0.4 for m in sps) < 10:
            vehicle.heartbeat(2, 12, 129)
            vehicle.pose(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
            vehicle.obstacle_distance(np.full(6, np.inf), 60.0, 0.0, 0.0, 5.0)
            vehicle.manual_control(-1000, 0, 500, 0)  # ignored: sticks come from the joystick
            joystick.manual_control(0, 1000, 500, 0)  # full right
            sps.extend(
                m for m in vehicle.poll(0.02) if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
            )
    finally:
        stop.set()
        thread.join(timeout=10)
        vehicle.close()
        joystick.close()
    # right = body -y = NED east (+y) for a nose-north vehicle; the vehicle link's "full
    # back" would show as vx < 0
    assert sum(m.vy > 0.4 for m in sps) >= 10
    assert min(m.vx for m in sps) > -0.05
    assert not thread.is_alive() and out["summary"].ticks >= 10
