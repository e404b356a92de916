"""Helpers for the MAVLink suites: start `tramline run` on a free loopback port, talk to it with
pymavlink, and always stop it.

Every wait is bounded (a deadline in wall seconds), and nothing asserts on timing.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from conftest import free_port  # noqa: E402

mavlink = mavutil.mavlink

HOME = (36.94, 30.84)


class Bridge:
    """A running `tramline run --mavlink udpin:127.0.0.1:PORT` and a pymavlink client to it."""

    def __init__(self, binary: Path, state_dir: Path, extra=(), speedup: float = 20.0,
                 prefix=()):
        # prefix: what runs the binary, e.g. ("qemu-aarch64", "-L", SYSROOT) for an arm64 build.
        self.prefix = list(prefix)
        self.binary = binary
        self.state_dir = state_dir
        self.extra = list(extra)
        self.speedup = speedup
        self.proc = None
        self.conn = None
        self.port = None
        self.log = state_dir / "bridge.log"

    def start(self):
        self.port = free_port()
        cmd = [
            *self.prefix, str(self.binary), "run",
            "--speedup", str(self.speedup),
            "--mavlink", f"udpin:127.0.0.1:{self.port}",
            "--state-dir", str(self.state_dir),
            *self.extra,
        ]
        self.state_dir.mkdir(parents=True, exist_ok=True)
        logf = open(self.log, "ab")
        self.proc = subprocess.Popen(cmd, stdout=logf, stderr=logf)
        logf.close()
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=255, source_component=190,
            dialect="ardupilotmega",
        )
        # The vehicle's udpin link answers peers it has heard: say hello until it does.
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            self.gcs_heartbeat()
            m = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and m.get_srcSystem() == 1:
                self.conn.target_system = 1
                self.conn.target_component = 1
                return self
            if self.proc.poll() is not None:
                break
        raise AssertionError(f"no heartbeat from tramline run; log:\n{self.log.read_text()}")

    def gcs_heartbeat(self):
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def stop(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        code = None if self.proc is None else self.proc.returncode
        self.proc = None
        return code

    def recv(self, types, timeout=10.0, cond=None):
        """The next message of `types` (a name or a list) meeting `cond`, or None at the deadline."""
        deadline = time.monotonic() + timeout
        last_hb = 0.0
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now - last_hb > 1.0:
                self.gcs_heartbeat()
                last_hb = now
            m = self.conn.recv_match(type=types, blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_srcSystem() != 1:
                continue
            if cond is None or cond(m):
                return m
        return None

    def command(self, cmd, *params, timeout=5.0, attempts=3):
        """COMMAND_LONG until its COMMAND_ACK, resent with the confirmation counted up when
        none comes within `timeout` (the MAVLink command protocol, as ground stations do: a
        UDP datagram can be lost, e.g. behind a flood)."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(attempts):
            self.conn.mav.command_long_send(1, 1, cmd, confirmation, *p)
            ack = self.recv("COMMAND_ACK", timeout, lambda m: m.command == cmd)
            if ack is not None:
                return ack
        return None

    # ---- missions -------------------------------------------------------------------------

    def fly(self, items, timeout=180):
        """Uploads `items`, arms, enters AUTO and waits for "Mission complete" (each text at most
        `timeout` s after the last); returns the "Reached waypoint #N" texts on the way, in
        order. Fails naming the step that did not happen."""
        ack = self.upload(items)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
        ack = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ("arm", ack)
        ack = self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                           10)  # AUTO
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ("AUTO", ack)
        reached = []
        while True:
            m = self.recv("STATUSTEXT", timeout,
                          lambda m: "Reached" in m.text or "Mission complete" in m.text)
            assert m is not None, (reached, self.log.read_text()[-3000:])
            if "Mission complete" in m.text:
                return reached
            reached.append(m.text)

    def upload(self, items, timeout=30.0, mission_type=mavlink.MAV_MISSION_TYPE_MISSION):
        """Uploads MISSION_ITEM_INT tuples (of mission_type); returns the MISSION_ACK."""
        self.conn.mav.mission_count_send(1, 1, len(items), mission_type)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2.0)
            if m is None:
                continue
            if m.get_type() == "MISSION_ACK":
                return m
            it = items[m.seq]
            self.conn.mav.mission_item_int_send(1, 1, m.seq, *it[1:], mission_type)
        return None

    def download(self, timeout=30.0, mission_type=mavlink.MAV_MISSION_TYPE_MISSION):
        self.conn.mav.mission_request_list_send(1, 1, mission_type)
        c = self.recv("MISSION_COUNT", 5.0)
        assert c is not None, "no MISSION_COUNT"
        got = []
        deadline = time.monotonic() + timeout
        for seq in range(c.count):
            m = None
            while m is None and time.monotonic() < deadline:
                self.conn.mav.mission_request_int_send(1, 1, seq, mission_type)
                m = self.recv("MISSION_ITEM_INT", 1.0, lambda x, s=seq: x.seq == s)
            assert m is not None, f"item {seq} not sent"
            got.append(m)
        self.conn.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        return got


def waypoint(seq, lat, lon, frame=None, command=None, hold=0.0):
    """A MISSION_ITEM_INT as (seq, frame, command, current, autocontinue, p1..p4, x, y, z)."""
    return (
        seq,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame is None else frame,
        mavlink.MAV_CMD_NAV_WAYPOINT if command is None else command,
        0, 1, float(hold), 0.0, 0.0, 0.0,
        int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0,
    )


def offset(north_m, east_m, origin=HOME):
    """A point north_m, east_m from origin (small distances)."""
    import math
    lat0, lon0 = origin
    dlat = north_m / 111_132.954
    dlon = east_m / (111_319.488 * math.cos(math.radians(lat0)))
    return lat0 + dlat, lon0 + dlon


def small_mission():
    """Home and three waypoints: 6 m north, 2 m east of that, then back south 4 m."""
    pts = [offset(6, 0), offset(6, 2), offset(2, 2)]
    return [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL)] + [
        waypoint(i + 1, lat, lon) for i, (lat, lon) in enumerate(pts)
    ]
