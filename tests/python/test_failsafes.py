"""The failsafes (docs/run.md, "Failsafes") against the real `tramline run` in SITL, with pymavlink.

* The ground station's heartbeats stop: RTL (FS_ACTION 1) within FS_TIMEOUT + 5 s, system_status
  CRITICAL and one CRITICAL STATUSTEXT; heartbeats again: CRITICAL clears, the robot stays in RTL.
* A `.plan` whose geoFence (a U) cuts the leg between two waypoints inside it: the robot holds
  before the edge, stopped inside the polygon, and the flight log has the failsafe event.

The battery, RoboteQ, GPS-quality and compass failsafes need faults the SITL cannot be told to
make from outside; the Rust tests in bridge/src/mavlink/tests.rs cover them.
Every wait is bounded; every bridge is stopped.
"""

import json
import math
import time
from pathlib import Path

from mcap.reader import make_reader

from mavlink_helpers import HOME, Bridge, mavlink, offset, waypoint


def local(lat, lon):
    """(east, north) metres from HOME (small distances)."""
    n = (lat - HOME[0]) * 111_132.954
    e = (lon - HOME[1]) * 111_319.488 * math.cos(math.radians(HOME[0]))
    return e, n


def set_param(b, name, value):
    b.conn.mav.param_set_send(1, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
    m = b.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == name)
    assert m is not None and m.param_value == value, f"{name} not set: {m}"


def arm_and_auto(b):
    ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    ack = b.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack


def test_gcs_heartbeat_loss_rtl_within_fs_timeout_then_critical_clears(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state", speedup=5.0)
    try:
        b.start()
        set_param(b, "FS_GCS_ENABLE", 1)
        set_param(b, "FS_ACTION", 1)
        set_param(b, "FS_TIMEOUT", 2.0)
        # 60 m north: about a minute of robot time, 12 s at --speedup 5.
        items = [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL), waypoint(1, *offset(60, 0))]
        assert b.upload(items).type == mavlink.MAV_MISSION_ACCEPTED
        arm_and_auto(b)
        hb = b.recv("HEARTBEAT", 5.0, lambda h: h.custom_mode == 10)
        assert hb is not None and hb.system_status == mavlink.MAV_STATE_ACTIVE
        # Silence: read without sending heartbeats, for at most FS_TIMEOUT + 5 s.
        stopped = time.monotonic()
        rtl, texts = None, []
        while rtl is None and time.monotonic() - stopped < 2.0 + 5.0:
            m = b.conn.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1:
                continue
            if m.get_type() == "STATUSTEXT":
                texts.append((m.severity, m.text))
            elif m.custom_mode == 11:
                rtl = m
        waited = time.monotonic() - stopped
        print(f"RTL {waited:.1f} s after the last heartbeat (FS_TIMEOUT 2 s)")
        assert rtl is not None, f"no RTL {waited:.1f} s after the heartbeats stopped: {texts}"
        assert waited > 1.0, f"RTL after {waited:.1f} s, before FS_TIMEOUT 2 s had passed"
        assert rtl.system_status == mavlink.MAV_STATE_CRITICAL
        # recv() sends heartbeats again: CRITICAL clears, RTL goes on.
        def note(m):
            texts.append((m.severity, m.text))
            return m.text == "GCS heartbeat back"
        back = b.recv("STATUSTEXT", 5.0, note)
        assert back is not None, texts
        assert (mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: GCS lost: RTL") in texts, texts
        hb = b.recv("HEARTBEAT", 5.0, lambda h: h.system_status != mavlink.MAV_STATE_CRITICAL)
        assert hb is not None and hb.custom_mode == 11, hb
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    finally:
        assert b.stop() == 0


# A U around home, east/north metres: arms x in [-5, 5] and [15, 25], the notch between them from
# y = 5 up to y = 20 (outside the fence).
U = [(-5, -5), (25, -5), (25, 20), (15, 20), (15, 5), (5, 5), (5, 20), (-5, 20)]


def clearance(e, n):
    """Distance from (e, n) to the U's boundary: positive inside, negative outside."""
    inside = False
    d = math.inf
    for (ax, ay), (bx, by) in zip(U, U[1:] + U[:1]):
        if (ay > n) != (by > n) and e < ax + (n - ay) * (bx - ax) / (by - ay):
            inside = not inside
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((e - ax) * dx + (n - ay) * dy) / (dx * dx + dy * dy)))
        d = min(d, math.hypot(e - (ax + t * dx), n - (ay + t * dy)))
    return d if inside else -d


def fence_plan(path: Path):
    def simple(i, north, east):
        lat, lon = offset(north, east)
        return {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": i,
                "frame": 3, "params": [0, 0, 0, None, lat, lon, 0]}
    polygon = [list(offset(n, e)) for e, n in U]
    plan = {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "geoFence": {"version": 2, "circles": [],
                     "polygons": [{"inclusion": True, "version": 1, "polygon": polygon}]},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {"version": 2, "firmwareType": 3, "vehicleType": 10, "cruiseSpeed": 1,
                    "hoverSpeed": 1, "plannedHomePosition": [HOME[0], HOME[1], 0],
                    "items": [simple(1, 15, 0), simple(2, 15, 20)]},
    }
    path.write_text(json.dumps(plan))


def test_a_fence_uploaded_over_mavlink_is_enforced_downloaded_and_kept(tramline_bin, tmp_path):
    """QGroundControl's way: the geofence as MAV_MISSION_TYPE_FENCE items."""
    fence_type = mavlink.MAV_MISSION_TYPE_FENCE
    # An inclusion square 10–30 m north of home (home outside it), then an exclusion circle.
    square = [offset(10, -10), offset(10, 10), offset(30, 10), offset(30, -10)]
    items = [waypoint(i, lat, lon, frame=mavlink.MAV_FRAME_GLOBAL, hold=4.0,
                      command=mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
             for i, (lat, lon) in enumerate(square)]
    items.append(waypoint(4, *offset(20, 0), frame=mavlink.MAV_FRAME_GLOBAL, hold=3.0,
                          command=mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION))
    want = [(it[2], it[5], it[9], it[10]) for it in items]
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state)
    try:
        b.start()
        ack = b.upload(items, mission_type=fence_type)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
        assert ack.mission_type == fence_type
        text = b.recv("STATUSTEXT", 5.0, lambda m: m.text.startswith("Fence"))
        assert text is not None and text.text == "Fence: 2 zones stored", text
        got = b.download(mission_type=fence_type)
        assert [(m.command, m.param1, m.x, m.y) for m in got] == want
        # The mission is another list: still empty.
        assert b.download() == []
        # Enforced: with FENCE_ENABLE the robot at home, outside the square, may not arm.
        set_param(b, "FENCE_ENABLE", 1)
        ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result != mavlink.MAV_RESULT_ACCEPTED, ack
        why = b.recv("STATUSTEXT", 5.0, lambda m: m.text.startswith("PreArm"))
        assert why is not None and why.text == "PreArm: robot outside the fence", why
    finally:
        assert b.stop() == 0
    # Kept across a restart, with the parameters.
    stored = json.loads((state / "mission.plan").read_text())
    assert len(stored["geoFence"]["polygons"][0]["polygon"]) == 4
    assert stored["geoFence"]["circles"][0]["circle"]["radius"] == 3.0
    b = Bridge(tramline_bin, state)
    try:
        b.start()
        got = b.download(mission_type=fence_type)
        assert [(m.command, m.param1, m.x, m.y) for m in got] == want
    finally:
        assert b.stop() == 0


def test_a_plan_geofence_across_the_mission_holds_inside_the_fence(tramline_bin, tmp_path):
    plan = tmp_path / "fenced.plan"
    fence_plan(plan)
    logs = tmp_path / "logs"
    b = Bridge(tramline_bin, tmp_path / "state",
               extra=["--mission", str(plan), "--log-dir", str(logs)])
    try:
        b.start()
        set_param(b, "FENCE_ENABLE", 1)
        arm_and_auto(b)
        fs = b.recv("STATUSTEXT", 90.0, lambda m: m.text.startswith("Failsafe"))
        assert fs is not None, "no failsafe before the fence"
        assert fs.text == "Failsafe: fence: HOLD" and fs.severity == mavlink.MAV_SEVERITY_CRITICAL
        hb = b.recv("HEARTBEAT", 5.0, lambda h: h.custom_mode == 4)
        assert hb is not None and hb.system_status == mavlink.MAV_STATE_CRITICAL
        # Stopped, inside the polygon, short of the notch's edge at east 5 m.
        hud = b.recv("VFR_HUD", 10.0, lambda m: m.groundspeed == 0.0)
        assert hud is not None
        time.sleep(0.5)
        pos = b.recv("GLOBAL_POSITION_INT", 5.0)
        e, n = local(pos.lat * 1e-7, pos.lon * 1e-7)
        c = clearance(e, n)
        print(f"stopped at east {e:.2f} m, north {n:.2f} m: {c:.2f} m inside the fence")
        assert c >= 0.0 and 0.0 < e < 5.0, f"stopped at east {e:.2f} m, north {n:.2f} m, {c:.2f} m inside"
        # The fence was stored with the mission.
        stored = json.loads((tmp_path / "state" / "mission.plan").read_text())
        assert len(stored["geoFence"]["polygons"][0]["polygon"]) == len(U)
    finally:
        assert b.stop() == 0
    log = [p for p in logs.glob("*.mcap") if not p.name.endswith(".recovered.mcap")]
    assert len(log) == 1, log
    with open(log[0], "rb") as f:
        events = [json.loads(m.data) for _, c, m in make_reader(f).iter_messages()
                  if c.topic == "/vehicle/event"]
    fence = [e for e in events if e["kind"] == "failsafe"]
    assert fence and fence[0]["which"] == "fence" and fence[0]["action"] == "HOLD", events
    assert fence[0]["value"] > 0.0, fence[0]
