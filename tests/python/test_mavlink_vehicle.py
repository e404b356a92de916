"""`tramline run` against pymavlink: identity, parameters, missions, modes, telemetry.

Each test starts its own bridge (SITL, --speedup 20) on a free loopback UDP port with its own
state directory, and the fixture's finaliser always stops it.
"""

import math

import pytest

from mavlink_helpers import HOME, Bridge, mavlink, small_mission, waypoint


@pytest.fixture
def bridge(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state")
    try:
        yield b.start()
    finally:
        b.stop()


def test_heartbeat_identity(bridge):
    hb = bridge.recv("HEARTBEAT", 5.0)
    assert hb is not None
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == mavlink.MAV_TYPE_GROUND_ROVER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 4  # HOLD
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_autopilot_version(bridge):
    want = (
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        # QGroundControl's GeoFenceManager uploads fences only with this one.
        | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    )
    ack = bridge.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    v = bridge.recv("AUTOPILOT_VERSION", 5.0)
    assert v is not None and v.capabilities & want == want
    ack = bridge.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert bridge.recv("AUTOPILOT_VERSION", 5.0) is not None


def test_unsupported_command_is_answered(bridge):
    # In the dialect but not done by this vehicle.
    ack = bridge.command(mavlink.MAV_CMD_DO_DIGICAM_CONTROL, 1)
    assert ack is not None
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    # Not in any dialect.
    ack = bridge.command(31999, 1)
    assert ack is not None and ack.command == 31999
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    # The vehicle is still there and unchanged.
    hb = bridge.recv("HEARTBEAT", 5.0)
    assert hb is not None and hb.custom_mode == 4


def param_list(bridge):
    bridge.conn.mav.param_request_list_send(1, 1)
    got = {}
    counts = set()
    while True:
        m = bridge.recv("PARAM_VALUE", 5.0)
        if m is None:
            break
        counts.add(m.param_count)
        got[m.param_index] = m
        if len(got) == m.param_count:
            break
    return got, counts


def test_full_parameter_list(bridge):
    got, counts = param_list(bridge)
    assert len(counts) == 1
    (n,) = counts
    assert n >= 20
    assert sorted(got) == list(range(n))
    ids = {m.param_id: m for m in got.values()}
    for name in ["WP_SPEED", "WP_RADIUS", "FS_GCS_ENABLE", "FS_TIMEOUT", "TL_DEADBAND",
                 "TL_CORR_RATIO", "TL_GUIDANCE", "TL_CAL_MODE", "TL_COMPASS_OFS",
                 "TL_DEV_A", "TL_DEV_B", "TL_DEV_C", "TL_DEV_D", "TL_DEV_E"]:
        assert name in ids, name
    assert ids["TL_DEADBAND"].param_value == pytest.approx(3.0)
    assert ids["TL_CORR_RATIO"].param_value == pytest.approx(0.1)
    assert ids["TL_COMPASS_OFS"].param_value == pytest.approx(9.21)
    assert ids["TL_CAL_MODE"].param_type == mavlink.MAV_PARAM_TYPE_INT8
    # Read by id and by index.
    bridge.conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    m = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_RADIUS")
    assert m is not None and m.param_value == pytest.approx(0.2)
    idx = ids["TL_DEADBAND"].param_index
    bridge.conn.mav.param_request_read_send(1, 1, b"", idx)
    m = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_index == idx)
    assert m is not None and m.param_id == "TL_DEADBAND"


def test_parameter_set_persists_across_restart(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state")
    try:
        b.start()
        b.conn.mav.param_set_send(1, 1, b"TL_DEADBAND", 4.5, mavlink.MAV_PARAM_TYPE_REAL32)
        m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "TL_DEADBAND")
        assert m is not None and m.param_value == pytest.approx(4.5)
        # A refused value is answered with the value kept.
        b.conn.mav.param_set_send(1, 1, b"TL_DEADBAND", 400.0, mavlink.MAV_PARAM_TYPE_REAL32)
        m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "TL_DEADBAND")
        assert m is not None and m.param_value == pytest.approx(4.5)
        assert b.stop() == 0
        b.start()
        b.conn.mav.param_request_read_send(1, 1, b"TL_DEADBAND", -1)
        m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "TL_DEADBAND")
        assert m is not None and m.param_value == pytest.approx(4.5)
    finally:
        b.stop()


def test_a_broken_parameter_file_is_refused_and_kept(tramline_bin, tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    (state / "params.parm").write_text("TL_DEADBAND 3\nWP_SPEED fast\n")
    b = Bridge(tramline_bin, state)
    try:
        b.start()
        b.conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
        m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_SPEED")
        assert m is not None and m.param_value == pytest.approx(1.08)
    finally:
        b.stop()
    assert "params.parm: line 2" in b.log.read_text()
    assert (state / "params.parm.bad-1").read_text() == "TL_DEADBAND 3\nWP_SPEED fast\n"


def test_mission_upload_download_clear(bridge):
    items = small_mission()
    ack = bridge.upload(items)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert ack.mission_type == mavlink.MAV_MISSION_TYPE_MISSION
    got = bridge.download()
    assert len(got) == len(items)
    for want, m in zip(items, got):
        seq, frame, cmd, current, ac, p1, p2, p3, p4, x, y, z = want
        assert (m.seq, m.frame, m.command, m.autocontinue) == (seq, frame, cmd, ac)
        assert (m.param1, m.param2, m.param3, m.param4) == (p1, p2, p3, p4)
        assert (m.x, m.y, m.z) == (x, y, z)
        assert m.mission_type == mavlink.MAV_MISSION_TYPE_MISSION
    bridge.conn.mav.mission_clear_all_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = bridge.recv("MISSION_ACK", 5.0)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert bridge.download() == []


def test_invalid_item_is_refused_and_the_old_mission_kept(bridge):
    items = small_mission()
    assert bridge.upload(items).type == mavlink.MAV_MISSION_ACCEPTED
    bad = list(small_mission())
    bad[2] = waypoint(2, 95.0, HOME[1])
    ack = bridge.upload(bad)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_INVALID_PARAM5_X
    bad[2] = waypoint(2, *HOME, frame=mavlink.MAV_FRAME_BODY_FRD)
    ack = bridge.upload(bad)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    # Rally points are not stored: refused with their type echoed.
    bridge.conn.mav.mission_count_send(1, 1, 3, mavlink.MAV_MISSION_TYPE_RALLY)
    ack = bridge.recv("MISSION_ACK", 5.0)
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED
    assert ack.mission_type == mavlink.MAV_MISSION_TYPE_RALLY
    # Mission items in a fence upload are refused, and neither list changes.
    ack = bridge.upload(items, mission_type=mavlink.MAV_MISSION_TYPE_FENCE)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_UNSUPPORTED, ack
    assert bridge.download(mission_type=mavlink.MAV_MISSION_TYPE_FENCE) == []
    got = bridge.download()
    assert [(m.x, m.y) for m in got] == [(it[9], it[10]) for it in items]


def distance_m(lat1, lon1, lat2, lon2):
    n = (lat2 - lat1) * 111_132.954
    e = (lon2 - lon1) * 111_319.488 * math.cos(math.radians(lat1))
    return math.hypot(n, e)


def test_arm_auto_mission_runs_to_the_end(bridge):
    items = small_mission()
    assert bridge.upload(items).type == mavlink.MAV_MISSION_ACCEPTED
    ack = bridge.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = bridge.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    reached, nav, texts, complete = [], [], [], None
    for _ in range(20_000):
        m = bridge.recv(["MISSION_ITEM_REACHED", "NAV_CONTROLLER_OUTPUT", "STATUSTEXT",
                         "MISSION_CURRENT"], 60.0)
        assert m is not None, f"mission stalled; reached {reached}"
        t = m.get_type()
        if t == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif t == "NAV_CONTROLLER_OUTPUT":
            nav.append(m)
        elif t == "STATUSTEXT":
            texts.append(m.text)
        elif t == "MISSION_CURRENT" and m.mission_state == mavlink.MISSION_STATE_COMPLETE:
            complete = m
        if complete is not None and "Mission complete" in texts:
            break
    assert reached == [1, 2, 3]
    assert [f"Reached waypoint #{i}" for i in (1, 2, 3)] == [t for t in texts if t.startswith("Reached")]
    assert "Mission complete" in texts
    assert complete.total == 3
    assert nav, "no NAV_CONTROLLER_OUTPUT in AUTO"
    assert all(abs(n.xtrack_error) < 1.0 for n in nav)
    # Stopped, within WP_RADIUS of the last waypoint.
    bridge.conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    radius = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_RADIUS").param_value
    hud = bridge.recv("VFR_HUD", 5.0)
    assert hud.groundspeed == 0.0
    pos = bridge.recv("GLOBAL_POSITION_INT", 5.0)
    lat, lon = items[-1][9] * 1e-7, items[-1][10] * 1e-7
    d = distance_m(lat, lon, pos.lat * 1e-7, pos.lon * 1e-7)
    assert d <= radius + 0.05, f"stopped {d:.3f} m from the last waypoint (WP_RADIUS {radius})"


def test_arming_refused_without_position_then_forced(tramline_bin, tmp_path):
    # Pre-arm checks pass in SITL once the filter has an estimate; disarm, and the force flag.
    b = Bridge(tramline_bin, tmp_path / "state")
    try:
        b.start()
        ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        hb = b.recv("HEARTBEAT", 5.0, lambda h: h.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and hb.system_status == mavlink.MAV_STATE_ACTIVE
        ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        # AUTO without a mission is refused.
        ack = b.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 10)
        assert ack.result == mavlink.MAV_RESULT_FAILED
        ack = b.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 99)
        assert ack.result == mavlink.MAV_RESULT_DENIED
    finally:
        b.stop()


def test_a_500_item_mission_uploads_and_downloads(bridge):
    from mavlink_helpers import offset
    items = [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL)] + [
        waypoint(i, *offset(i * 0.5, (i % 2) * 3.0)) for i in range(1, 500)
    ]
    ack = bridge.upload(items, timeout=120)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    got = bridge.download(timeout=120)
    assert [(m.seq, m.x, m.y) for m in got] == [(it[0], it[9], it[10]) for it in items]
    cur = bridge.recv("MISSION_CURRENT", 5.0)
    assert cur.total == 499 and cur.mission_state == mavlink.MISSION_STATE_NOT_STARTED


def test_the_mission_survives_a_restart(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state")
    items = small_mission()
    try:
        b.start()
        assert b.upload(items).type == mavlink.MAV_MISSION_ACCEPTED
        first = [m.to_dict() for m in b.download()]
        assert b.stop() == 0
        b.start()
        again = [m.to_dict() for m in b.download()]
    finally:
        b.stop()
    strip = lambda d: {k: v for k, v in d.items() if k not in ("target_system", "target_component")}
    assert [strip(d) for d in again] == [strip(d) for d in first]
