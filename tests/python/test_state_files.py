"""State files of `tramline run --state-dir` (docs/run.md, "State files"): a bridge killed with
SIGKILL and restarted comes back with the same parameters, mission, current item and home; a
damaged mission file is refused naming the file and the reason, the defaults are used, and the
original is kept as mission.plan.bad-1 with its bytes unchanged.
"""

import json

from mavlink_helpers import HOME, Bridge, mavlink, offset, small_mission

MOVED_HOME = offset(3.0, -4.0)


def kill(b):
    """SIGKILL, as a power cut would: nothing gets written on the way out."""
    b.conn.close()
    b.conn = None
    b.proc.kill()
    b.proc.wait(timeout=10)
    b.proc = None


def param(b, name):
    b.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == name)
    assert m is not None, f"no PARAM_VALUE for {name}"
    return m.param_value


def home(b):
    b.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    h = b.recv("HOME_POSITION", 5.0)
    assert h is not None, "no HOME_POSITION"
    return h.latitude / 1e7, h.longitude / 1e7


def current(b, want, timeout=10.0):
    """The first MISSION_CURRENT with seq == want, else the last one seen."""
    last = []

    def ok(m):
        last.append(m.seq)
        return m.seq == want

    m = b.recv("MISSION_CURRENT", timeout, ok)
    return want if m is not None else (last[-1] if last else None)


def test_a_killed_bridge_restarts_with_its_parameters_mission_item_and_home(tramline_bin, tmp_path):
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state)
    try:
        b.start()
        assert b.upload(small_mission()).type == mavlink.MAV_MISSION_ACCEPTED
        first = [(m.seq, m.x, m.y) for m in b.download()]
        b.conn.mav.param_set_send(1, 1, b"WP_SPEED", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
        assert b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_SPEED").param_value == 0.5
        ack = b.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert current(b, 2) == 2
        ack = b.command(mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, *MOVED_HOME, 0)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        moved = home(b)
        assert abs(moved[0] - HOME[0]) > 2e-5, moved  # 3 m north of the default home
        # The state file is written on the next tick after the change: wait until it says so.
        b.recv("HEARTBEAT", 2.0)
        kill(b)

        parm = (state / "params.parm").read_text()
        assert parm.startswith("# tramline v1 crc32 "), parm[:60]
        assert "\nWP_SPEED 0.5\n" in parm
        plan = json.loads((state / "mission.plan").read_text())
        assert plan["fileType"] == "Plan" and len(plan["mission"]["items"]) == 3
        assert plan["tramline_check"].startswith("v1 crc32 ")
        vs = (state / "vehicle.state").read_text()
        assert vs.startswith("# tramline v1 crc32 ") and "\nMISSION_CURRENT 2\n" in vs, vs

        b.start()
        assert param(b, "WP_SPEED") == 0.5
        assert [(m.seq, m.x, m.y) for m in b.download()] == first
        assert current(b, 2) == 2
        assert home(b) == moved
        assert "tramline: warning" not in b.log.read_text()
    finally:
        b.stop()


def test_a_damaged_mission_file_is_refused_and_kept_aside(tramline_bin, tmp_path):
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state)
    try:
        b.start()
        assert b.upload(small_mission()).type == mavlink.MAV_MISSION_ACCEPTED
        assert b.stop() == 0
        plan = state / "mission.plan"
        raw = bytearray(plan.read_bytes())
        at = raw.index(b'"command": 16') + len(b'"command": 1')
        raw[at] = ord("7")  # a waypoint becomes a 17 (loiter): still valid JSON and a valid plan
        plan.write_bytes(bytes(raw))

        b.start()
        log = b.log.read_text()
        assert "mission.plan: checksum mismatch" in log, log
        aside = state / "mission.plan.bad-1"
        assert aside.read_bytes() == bytes(raw)
        assert not plan.exists()
        assert len(b.download()) <= 1  # no mission (at most the home item)
        lat, lon = home(b)
        assert abs(lat - HOME[0]) < 1e-6 and abs(lon - HOME[1]) < 1e-6
    finally:
        b.stop()
