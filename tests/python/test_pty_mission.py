"""The bridge on real pseudo-terminals through a whole mission, as two separate programs:
`tramline devices --pty --link-dir DIR` (the GPS, HMR3000 and RoboteQ simulators on ptys, fed
by the simulated robot in real time) and `tramline run --config robot.toml` (its ports the
links DIR/gps, DIR/compass, DIR/roboteq), driven by pymavlink over UDP on loopback.

1. A two-leg mission (8 m north, then 6.7 m on to 14 m north, 3 m east) uploaded, armed, AUTO: every item reached,
   "Mission complete", and the true robot (asked of `tramline devices`) and the vehicle's
   GLOBAL_POSITION_INT both stopped near the last waypoint.
2. The same mission with the GPS unplugged 4 m into the first leg (`unplug gps` on the
   simulators' standard input: the pty closed, the link removed) and replugged on a new pty:
   HOLD with "Failsafe: GPS lost: HOLD" and system_status CRITICAL, the robot standing still;
   then "Sensors back: resuming AUTO", AUTO again, and the mission completes.

Real time (speedup 1): about 25 s for the first test, 30 s for the second. Every wait has a deadline, and both
programs are stopped in `finally`.
"""

import math
import os
import time

import pytest

from mavlink_helpers import HOME, Bridge, mavlink, offset, waypoint
from pty_world import PtyWorld

MODE_HOLD, MODE_AUTO = 4, 10


def distance_m(lat1, lon1, lat2, lon2):
    n = (lat2 - lat1) * 111_132.954
    e = (lon2 - lon1) * 111_319.488 * math.cos(math.radians(lat1))
    return math.hypot(n, e)


def robot_toml(link_dir):
    return f"""[robot]
name = "pty-mission"
track_width_m = 1.40
max_speed_mps = 1.508

[gps]
port = "{link_dir}/gps"
baud = 115200

[compass]
port = "{link_dir}/compass"
baud = 19200

[motors]
port = "{link_dir}/roboteq"
baud = 115200
watchdog_ms = 500

[reconnect]
initial_ms = 20
max_ms = 200
"""


def mission():
    """Home, 8 m north, then 14 m north and 3 m east: legs of 8 and 6.7 m, a 27° turn (a
    90° turn onto a 10 m leg took 35 s of real time in a trial: too slow for CI)."""
    return [
        waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL),
        waypoint(1, *offset(8, 0)),
        waypoint(2, *offset(14, 3)),
    ]


@pytest.fixture
def rig(tramline_bin, tmp_path):
    links = tmp_path / "links"
    devices = PtyWorld(tramline_bin, links, tmp_path / "devices.log")
    bridge = None
    try:
        # The links exist before the bridge starts, each pointing at the printed pty.
        for name in ("gps", "compass", "roboteq"):
            assert os.readlink(devices.link(name)) == devices.paths[name]
        toml = tmp_path / "robot.toml"
        toml.write_text(robot_toml(links))
        bridge = Bridge(tramline_bin, tmp_path / "state", extra=["--config", str(toml)],
                        speedup=1.0)
        bridge.start()
        yield devices, bridge
    finally:
        if bridge is not None:
            bridge.stop()
        devices.stop()


def start_mission(bridge, items):
    ack = bridge.upload(items)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    # The pre-arm checks need a fix, a compass reading, the controller answering and an
    # estimate: retried for a while, the drivers having just opened the ports.
    deadline = time.monotonic() + 30
    while True:
        ack = bridge.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            break
        assert time.monotonic() < deadline, f"arming refused: {ack}; log:\n{bridge.log.read_text()}"
        time.sleep(0.5)
    ack = bridge.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         MODE_AUTO)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED


class Watch:
    """Everything of interest the vehicle sends, gathered while waiting for a condition."""

    TYPES = ["MISSION_ITEM_REACHED", "STATUSTEXT", "HEARTBEAT", "GLOBAL_POSITION_INT",
             "MISSION_CURRENT"]

    def __init__(self, bridge):
        self.bridge = bridge
        self.reached, self.texts = [], []
        self.heartbeat = self.position = self.current = None

    def until(self, done, timeout, what):
        deadline = time.monotonic() + timeout
        while not done(self):
            left = deadline - time.monotonic()
            assert left > 0, (f"no {what} within {timeout} s; reached {self.reached}, "
                              f"texts {self.texts}, last heartbeat {self.heartbeat}")
            m = self.bridge.recv(self.TYPES, min(left, 2.0))
            if m is None:
                continue
            t = m.get_type()
            if t == "MISSION_ITEM_REACHED":
                self.reached.append(m.seq)
            elif t == "STATUSTEXT":
                self.texts.append((m.severity, m.text))
            elif t == "HEARTBEAT":
                self.heartbeat = m
            elif t == "GLOBAL_POSITION_INT":
                self.position = m
            elif t == "MISSION_CURRENT":
                self.current = m

    def said(self, text):
        return any(t == text for _, t in self.texts)

    def complete(self):
        return (self.said("Mission complete") and self.current is not None
                and self.current.mission_state == mavlink.MISSION_STATE_COMPLETE)


def at_rest(devices, limit=10.0):
    """The true robot's position once it moves less than 5 mm in 0.5 s (it coasts some
    centimetres after a stop: the motors' 0.3 s lag), within `limit` seconds."""
    here = devices.where()
    deadline = time.monotonic() + limit
    while True:
        time.sleep(0.5)
        there = devices.where()
        if distance_m(here[0], here[1], there[0], there[1]) < 0.005:
            return there
        assert time.monotonic() < deadline, f"the robot did not come to rest within {limit} s"
        here = there


def check_the_end(devices, bridge, w, items):
    assert w.reached == [1, 2]
    assert [t for _, t in w.texts if t.startswith("Reached")] == [
        "Reached waypoint #1", "Reached waypoint #2"]
    bridge.conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    radius = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_RADIUS").param_value
    # The vehicle's estimate (GLOBAL_POSITION_INT) and the simulated robot's true position
    # both within WP_RADIUS (0.2 m) + 0.15 m of the last waypoint: the robot stops once
    # inside the radius, and the estimate carries the RTK fix's centimetres.
    lat, lon = items[-1][9] * 1e-7, items[-1][10] * 1e-7
    there = at_rest(devices)
    pos = bridge.recv("GLOBAL_POSITION_INT", 5.0)
    d_est = distance_m(lat, lon, pos.lat * 1e-7, pos.lon * 1e-7)
    d_true = distance_m(lat, lon, there[0], there[1])
    print(f"at rest {d_true:.3f} m (truth) / {d_est:.3f} m (estimate) from the last waypoint, "
          f"WP_RADIUS {radius:.2f} m")
    assert d_est <= radius + 0.15, f"estimate {d_est:.3f} m from the last waypoint"
    assert d_true <= radius + 0.15, f"true robot {d_true:.3f} m from the last waypoint"


def test_a_whole_mission_on_ptys(rig):
    devices, bridge = rig
    items = mission()
    t0 = time.monotonic()
    start_mission(bridge, items)
    t1 = time.monotonic()
    w = Watch(bridge)
    w.until(Watch.complete, 90.0, "Mission complete")
    print(f"armed and in AUTO after {t1 - t0:.1f} s; mission complete after {time.monotonic() - t1:.1f} s")
    check_the_end(devices, bridge, w, items)
    # Nothing went wrong on the way.
    assert not any(t.startswith("Failsafe") for _, t in w.texts), w.texts


def test_gps_unplugged_and_replugged_mid_mission(rig):
    devices, bridge = rig
    items = mission()
    start_mission(bridge, items)
    w = Watch(bridge)

    # 4 m into the first leg (the vehicle's estimate), unplug the GPS.
    w.until(lambda w: w.position is not None
            and distance_m(*HOME, w.position.lat * 1e-7, w.position.lon * 1e-7) >= 4.0,
            60.0, "4 m driven")
    old_pty = os.readlink(devices.link("gps"))
    assert devices.ask("unplug gps") == "unplugged gps"
    assert not os.path.lexists(devices.link("gps"))

    # HOLD, CRITICAL, and the failsafe text.
    w.until(lambda w: w.said("Failsafe: GPS lost: HOLD") and w.heartbeat is not None
            and w.heartbeat.custom_mode == MODE_HOLD
            and w.heartbeat.system_status == mavlink.MAV_STATE_CRITICAL,
            30.0, "HOLD with the GPS lost")
    severity = [s for s, t in w.texts if t == "Failsafe: GPS lost: HOLD"][0]
    assert severity == mavlink.MAV_SEVERITY_CRITICAL
    assert w.reached == [], "no item is reached before the unplug at 4 m of an 8 m leg"
    # The robot comes to rest while it holds, and stays there: under 1 cm in 2 s more.
    a = at_rest(devices)
    time.sleep(2.0)
    b = devices.where()
    assert distance_m(a[0], a[1], b[0], b[1]) < 0.01, (a, b)
    # Held on the first leg, some 4-5 m from home (it stops within the GPS timeout, 1 s).
    held = distance_m(*HOME, b[0], b[1])
    print(f"held {held:.2f} m from home with the GPS unplugged")
    assert 3.5 <= held <= 7.0, held

    # Replug: a new pty behind the same link; the bridge reopens it and the mission resumes.
    answer = devices.ask("replug gps")
    word, name, new_pty = answer.split()
    assert (word, name) == ("replugged", "gps"), answer
    assert os.readlink(devices.link("gps")) == new_pty
    print(f"GPS unplugged from {old_pty}, replugged on {new_pty}")
    w.until(lambda w: w.said("Sensors back: resuming AUTO") and w.heartbeat is not None
            and w.heartbeat.custom_mode == MODE_AUTO
            and w.heartbeat.system_status == mavlink.MAV_STATE_ACTIVE,
            30.0, "AUTO resumed")
    w.until(Watch.complete, 90.0, "Mission complete")
    check_the_end(devices, bridge, w, items)
