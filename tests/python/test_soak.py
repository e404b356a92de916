"""The fault-injection soak (issue 9, "Soak"; docs/devices.md, "Soak").

Two processes, as on the robot: the world (`tramline devices --pty --speedup 10`: the simulated
robot with its GPS, HMR3000 and RoboteQ speaking their bytes on ptys) and the bridge
(`tramline run --config robot.toml --speedup 10`, `[robot] simulated = true`), with pymavlink
talking to the bridge through a lossy proxy (tests/python/lossy_proxy.py: 30% loss both ways,
10% of datagrams held back and delivered after the next). Every request is retried until its
answer comes through.

A PARAM_SET (WP_SPEED) and a mission of 4 lines x 10 m (3 m apart) are sent, the robot armed
and put in AUTO; during the mission the world injects a GPS dropout, a compass spike, RoboteQ
rejections (one retried, two in a row that stop the motors), a compass unplug and replug, and
the bridge is killed with SIGKILL and restarted on the same STATE_DIR while the world keeps
running. Asserted, with numbers:

- the mission completes: the true robot (`where`) ends within WP_RADIUS + 0.2 m of the last
  waypoint, every item was reached (the flight logs' "Reached waypoint #N"), and after the
  restart the bridge resumed at the persisted current item (not item 1);
- nothing persisted is lost: params.parm holds WP_SPEED, mission.plan equals the uploaded
  mission item for item, before and after the kill;
- the killed log is recoverable (`tramline log recover`, then the Python mcap reader), with
  messages up to within 1 s of wall time (10 s of robot time) of the last telemetry seen;
- every failsafe that should have triggered did, found in the logs (the /vehicle/event
  failsafe records: gps, compass and motors triggered and cleared; no gcs, battery or fence): the GPS dropout's
  "Failsafe: GPS lost: HOLD" and "Sensors back: resuming AUTO", the spiked compass readings
  rejected by the filter's innovation gate, the RoboteQ's `-` answers (counted in /raw/motors)
  and its "rejected (-), motors stopped" / "answering again" notices, the compass port's
  "lost" / "back" notices.

It prints a summary and writes it to soak.json in the test's tmp dir. Every wait is bounded;
every process is stopped by the fixture's finalizer, also on failure.
"""

import json
import math
import re
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

from conftest import free_port
from lossy_proxy import LossyProxy
from mavlink_helpers import HOME, mavlink, mavutil, offset, waypoint
from pty_world import PtyWorld

SPEEDUP = 10.0
MODE_AUTO = 10
WP_SPEED = 1.3
# 4 lines of 10 m, 3 m apart, joined by 3 m transits: (north, east) of each waypoint.
POINTS = [(10, 0), (10, 3), (0, 3), (0, 6), (10, 6), (10, 9), (0, 9)]


def mission():
    return [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL)] + [
        waypoint(i + 1, *offset(n, e)) for i, (n, e) in enumerate(POINTS)
    ]


def robot_toml(link_dir):
    return f"""[robot]
name = "soak"
track_width_m = 1.40
max_speed_mps = 1.508
simulated = true

[gps]
port = "{link_dir}/gps"

[compass]
port = "{link_dir}/compass"

[motors]
port = "{link_dir}/roboteq"
watchdog_ms = 500

[reconnect]
initial_ms = 20
max_ms = 200
"""


def distance_m(lat1, lon1, lat2, lon2):
    n = (lat2 - lat1) * 111_132.954
    e = (lon2 - lon1) * 111_319.488 * math.cos(math.radians(lat1))
    return math.hypot(n, e)


class Link:
    """pymavlink through the lossy proxy; every request retried until answered."""

    def __init__(self, proxy_port):
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{proxy_port}", source_system=255, source_component=190,
            dialect="ardupilotmega")
        self.conn.target_system, self.conn.target_component = 1, 1
        self.last_hb = 0.0
        self.last_gps_usec = None
        self.current = None

    def close(self):
        self.conn.close()

    def heartbeat(self):
        now = time.monotonic()
        if now - self.last_hb > 0.5:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                         0, 0, 0)
            self.last_hb = now

    def recv(self, types, timeout, cond=None):
        deadline = time.monotonic() + timeout
        types = [types] if isinstance(types, str) else list(types)
        want = types + ["GPS_RAW_INT", "MISSION_CURRENT"]
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.conn.recv_match(type=want, blocking=True, timeout=0.1)
            if m is None or m.get_srcSystem() != 1:
                continue
            t = m.get_type()
            if t == "GPS_RAW_INT":
                self.last_gps_usec = m.time_usec
            elif t == "MISSION_CURRENT":
                self.current = m
            if t in types and (cond is None or cond(m)):
                return m
        return None

    def pump(self, seconds):
        """Reads (and answers heartbeats) for `seconds`, keeping the latest telemetry."""
        self.recv("NONE", seconds)

    def until(self, cond, seconds, what):
        deadline = time.monotonic() + seconds
        while not cond():
            assert time.monotonic() < deadline, f"no {what} within {seconds} s"
            self.pump(0.05)

    def command(self, cmd, *params, timeout=30.0):
        p = list(params) + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout
        tries = 0
        while time.monotonic() < deadline:
            tries += 1
            self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
            ack = self.recv("COMMAND_ACK", 0.5, lambda m: m.command == cmd)
            if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
                return tries
        raise AssertionError(f"command {cmd} not accepted within {timeout} s ({tries} tries)")

    def param_set(self, name, value, timeout=30.0):
        deadline = time.monotonic() + timeout
        tries = 0
        while time.monotonic() < deadline:
            tries += 1
            self.conn.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
            m = self.recv("PARAM_VALUE", 0.5, lambda m: m.param_id == name)
            if m is not None and abs(m.param_value - value) < 1e-6:
                return tries
        raise AssertionError(f"PARAM_SET {name} {value} not confirmed within {timeout} s")

    def param(self, name, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
            m = self.recv("PARAM_VALUE", 0.5, lambda m: m.param_id == name)
            if m is not None:
                return m.param_value
        raise AssertionError(f"no PARAM_VALUE {name} within {timeout} s")

    def upload(self, items, timeout=60.0):
        """The mission protocol through the loss: MISSION_COUNT again while no request comes,
        each requested item sent (the vehicle re-requests what it did not get). Returns the
        number of MISSION_COUNTs sent."""
        deadline = time.monotonic() + timeout
        counts, last_heard = 0, 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - last_heard > 1.5:
                self.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
                counts += 1
                last_heard = time.monotonic()
            m = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 0.3)
            if m is None:
                continue
            last_heard = time.monotonic()
            if m.get_type() == "MISSION_ACK":
                if m.type == mavlink.MAV_MISSION_ACCEPTED:
                    return counts
                last_heard = 0.0  # cancelled (too many re-requests lost): start again
                continue
            if m.seq < len(items):
                self.conn.mav.mission_item_int_send(1, 1, m.seq, *items[m.seq][1:],
                                                    mavlink.MAV_MISSION_TYPE_MISSION)
        raise AssertionError(f"mission upload not accepted within {timeout} s")

    def arm_and_auto(self):
        deadline = time.monotonic() + 60
        while True:
            # Arming is refused until the drivers have a fix, a reading and the controller.
            try:
                self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=3.0)
                break
            except AssertionError:
                assert time.monotonic() < deadline, "arming refused for 60 s"
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                     MODE_AUTO)


class BridgeProc:
    """`tramline run --config robot.toml --speedup SPEEDUP` on a fixed udpin port."""

    def __init__(self, binary, toml, state, port):
        self.cmd = [str(binary), "run", "--config", str(toml), "--speedup", str(SPEEDUP),
                    "--mavlink", f"udpin:127.0.0.1:{port}", "--state-dir", str(state)]
        self.log = state / "bridge.log"
        state.mkdir(parents=True, exist_ok=True)
        self.proc = None

    def start(self):
        with open(self.log, "ab") as logf:
            self.proc = subprocess.Popen(self.cmd, stdout=logf, stderr=logf)

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        return None if self.proc is None else self.proc.returncode


@pytest.fixture
def soak(tramline_bin, tmp_path):
    links, state = tmp_path / "links", tmp_path / "state"
    toml = tmp_path / "robot.toml"
    toml.write_text(robot_toml(links))
    world = PtyWorld(tramline_bin, links, tmp_path / "devices.log", speedup=SPEEDUP)
    port = free_port()
    bridge = BridgeProc(tramline_bin, toml, state, port)
    proxy = link = None
    try:
        proxy = LossyProxy(port, seed=9)
        link = Link(proxy.port)
        bridge.start()
        yield world, bridge, proxy, link
    finally:
        if link is not None:
            link.close()
        bridge.stop()
        if proxy is not None:
            proxy.stop()
        world.stop()


def read_log(path):
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, json.loads(m.data))
                for _, c, m in make_reader(f).iter_messages(log_time_order=True)]


def texts(msgs):
    return [d["message"] for t, _, d in msgs if t == "/log"]


def plan_items(state):
    plan = json.loads((state / "mission.plan").read_text())
    return [(it["command"], round(it["params"][4], 7), round(it["params"][5], 7))
            for it in plan["mission"]["items"]]


def uploaded(items):
    return [(it[2], round(it[9] * 1e-7, 7), round(it[10] * 1e-7, 7)) for it in items[1:]]


def items_lost(items, state):
    """Uploaded mission items (after home) not found, the same, at their place in mission.plan."""
    want, got = uploaded(items), plan_items(state)
    return sum(1 for i, w in enumerate(want) if i >= len(got) or got[i] != w) + max(
        0, len(got) - len(want))


def kind(outcome):
    """A filter outcome's kind: "accepted", "rejected", "reseeded", "skipped", ..."""
    return next(iter(outcome)) if isinstance(outcome, dict) else outcome


def wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def spiked_outcomes(outputs):
    """The filter's outcome for each spiked reading the autopilot took, in one log: a reading
    25 degrees or more off the last unspiked one, taken at most 1 s of robot time before (the
    robot turns a few degrees a step; after a longer gap, such as the compass unplugged while
    the robot turned, the next reading starts afresh)."""
    base, out = None, []
    for d in outputs:
        h = d.get("calibrated_heading_deg")
        if h is None:
            continue
        if (base is not None and d["time_s"] - base[1] <= 1.0
                and abs(wrap(h - base[0])) >= 25.0):
            out.append(kind(d["compass"]))
        else:
            base = (h, d["time_s"])
    return out


def holds(msgs):
    """(why, robot seconds) of each sensor-loss HOLD: from its "Failsafe: ...: HOLD" to the
    next "Sensors back" (log times are robot time)."""
    out, start = [], None
    for t, log_time, d in msgs:
        if t != "/log":
            continue
        m = re.match(r"Failsafe: (GPS lost|compass lost|no estimate|estimator diverged): HOLD",
                     d["message"])
        if m and start is None:
            start = (m.group(1), log_time)
        elif d["message"].startswith("Sensors back") and start is not None:
            out.append((start[0], (log_time - start[1]) / 1e9))
            start = None
    return out


def at_rest(world, limit=20.0):
    here = world.where()
    deadline = time.monotonic() + limit
    while True:
        time.sleep(0.2)
        there = world.where()
        if distance_m(here[0], here[1], there[0], there[1]) < 0.005:
            return there
        assert time.monotonic() < deadline, f"the robot did not come to rest within {limit} s"
        here = there


def test_soak_faults_kill_and_lossy_link(soak, tramline_bin, tmp_path):
    world, bridge, proxy, link = soak
    state = tmp_path / "state"
    items = mission()
    t_start = time.monotonic()
    injected = Counter()

    # Before the mission: a parameter and the mission, through the loss.
    assert link.recv("HEARTBEAT", 30.0) is not None, bridge.log.read_text()
    param_tries = link.param_set("WP_SPEED", WP_SPEED)
    count_tries = link.upload(items)
    assert uploaded(items) == plan_items(state)
    radius = link.param("WP_RADIUS")
    link.arm_and_auto()

    def seq():
        return None if link.current is None else link.current.seq

    def north_m():
        lat, lon, _ = world.where()
        return (lat - HOME[0]) * 111_132.954

    # Line 1 (north), about 4 m in: a GPS dropout of 5 s of robot time.
    link.until(lambda: north_m() > 4.0, 40.0, "4 m driven north")
    world.inject("gps dropout 5")
    injected["gps dropout"] += 1
    link.pump(2.0)  # 20 s of robot time: HOLD, then the fix is back and AUTO resumes
    # A single rejection, retried by the driver.
    world.inject("roboteq reject 1")
    injected["roboteq reject"] += 1
    # Line 2 (to item 3, southward), 4 m in, driving straight: a compass spike of 40 degrees
    # on 5 readings (in a turn the filter may already be refusing readings, and the run of
    # refusals ends in a re-seed: docs/devices.md, "Soak").
    link.until(lambda: seq() is not None and seq() >= 3 and north_m() < 6.0, 40.0,
               "4 m into line 2")
    world.inject("compass spike 40 5")
    injected["compass spike"] += 1
    link.pump(0.5)
    # Two rejections in a row: the command fails, the driver stops the motors, then recovers.
    world.inject("roboteq reject 2")
    injected["roboteq reject"] += 1
    link.pump(0.5)
    # The compass pulled out for 0.3 s of wall time (3 s of robot time), then plugged back.
    assert world.ask("unplug compass") == "unplugged compass"
    link.pump(0.3)
    word, name, _ = world.ask("replug compass").split()
    assert (word, name) == ("replugged", "compass")
    injected["unplug"] += 1

    # Line 3 (item 5): kill -9 the bridge; the world keeps running.
    link.until(lambda: "Reached waypoint #4" in bridge.log.read_text(), 60.0, "item 4")
    # The flight log is flushed every 500 ms of wall time: 0.6 s after item 4 it is on disk,
    # and the robot is turning onto line 3 (about 6 s of robot time) or just on it.
    link.pump(0.6)
    last_gps_s = link.last_gps_usec / 1e6
    bridge.kill()
    injected["kill -9"] += 1
    # What the kill left behind.
    before = {f: (state / f).read_bytes() for f in ("params.parm", "mission.plan")}
    vehicle_state = (state / "vehicle.state").read_text()
    persisted = int(re.search(r"\nMISSION_CURRENT (\d+)\n", vehicle_state).group(1))
    lost = {"mission items changed by the kill": items_lost(items, state),
            "WP_SPEED missing from params.parm after the kill":
                int(f"\nWP_SPEED {WP_SPEED}\n" not in before["params.parm"].decode())}
    # What the old bridge sent before it died, still on its way, is read and forgotten.
    link.pump(0.5)
    logs = state / "logs"
    stderr_before_kill = bridge.log.read_text()
    killed = [p for p in logs.glob("*.mcap")]
    assert len(killed) == 1, killed
    killed = killed[0]
    assert not Path(str(killed) + ".stats.json").exists(), "the killed log was finished"
    p = subprocess.run([str(tramline_bin), "log", "recover", str(killed)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stdout + p.stderr
    recovered = killed.with_name(killed.stem + ".recovered.mcap")
    log1 = read_log(recovered)
    n_recovered = int(re.search(r"recovered (\d+) messages", p.stdout).group(1))
    assert n_recovered == len(log1)
    last_robot_s = max(d["time_s"] for t, _, d in log1 if t == "/autopilot/input")

    # The restart, on the same STATE_DIR: it comes back at the persisted item.
    bridge.start()
    assert link.recv("HEARTBEAT", 30.0) is not None, bridge.log.read_text()
    link.current = None
    link.until(lambda: link.current is not None, 20.0, "MISSION_CURRENT after the restart")
    resumed_at = link.current.seq
    lost["params.parm changed by the restart"] = int(
        (state / "params.parm").read_bytes() != before["params.parm"])
    lost["mission.plan changed by the restart"] = int(
        (state / "mission.plan").read_bytes() != before["mission.plan"])
    lost["WP_SPEED not read back after the restart"] = int(
        abs(link.param("WP_SPEED") - WP_SPEED) >= 1e-6)
    lost["mission items changed by the restart"] = items_lost(items, state)
    link.arm_and_auto()

    # To the end of the mission.
    link.until(lambda: link.current is not None
               and link.current.mission_state == mavlink.MISSION_STATE_COMPLETE, 60.0,
               "mission complete")
    there = at_rest(world)
    last = offset(*POINTS[-1])
    d_true = distance_m(last[0], last[1], there[0], there[1])
    world_faults = world.faults()
    assert bridge.stop() == 0
    wall_s = time.monotonic() - t_start
    after = [p for p in logs.glob("*.mcap") if p not in (killed, recovered)]
    assert len(after) == 1, after
    log2 = read_log(after[0])
    t1, t2 = texts(log1), texts(log2)
    both = t1 + t2

    def reached(ts):
        return [int(m.group(1)) for t in ts if (m := re.search(r"Reached waypoint #(\d+)", t))]

    raw_rx = "".join(d["text"] for t, _, d in log1 + log2
                     if t == "/raw/motors" and d["direction"] == "rx")
    minus = sum(1 for line in re.split(r"[\r\n]", raw_rx) if line == "-")
    outputs1 = [d for t, _, d in log1 if t == "/autopilot/output"]
    outputs2 = [d for t, _, d in log2 if t == "/autopilot/output"]
    outputs = outputs1 + outputs2
    gated = Counter(kind(d["compass"]) for d in outputs)
    spiked = spiked_outcomes(outputs1) + spiked_outcomes(outputs2)
    holds1, holds2 = holds(log1), holds(log2)
    lost_in_flush = sorted(set(range(1, persisted)) - set(reached(t1)))
    gps_holds = [h for what, h in holds1 + holds2 if what == "GPS lost"]
    long_gps_holds = [h for h in gps_holds if h >= 2.0]
    # The failsafe events of the flight logs (docs/run.md "Failsafes"): each trigger, by name.
    failsafes = Counter(d["which"] for t, _, d in log1 + log2
                        if t == "/vehicle/event" and d.get("kind") == "failsafe"
                        and d.get("action") != "cleared")
    cleared = Counter(d["which"] for t, _, d in log1 + log2
                      if t == "/vehicle/event" and d.get("kind") == "failsafe"
                      and d.get("action") == "cleared")

    summary = {
        "speedup": SPEEDUP,
        "wall_s": round(wall_s, 1),
        "faults_injected": dict(injected),
        "world_faults": world_faults,
        "mavlink_proxy": proxy.summary(),
        "retries": {"param_set_sends": param_tries, "mission_count_sends": count_tries},
        "recoveries": {
            "gps_lost_hold": both.count("Failsafe: GPS lost: HOLD"),
            "compass_lost_hold": both.count("Failsafe: compass lost: HOLD"),
            "resumed_auto": both.count("Sensors back: resuming AUTO"),
            "gps_lost_holds_s": [round(h, 1) for h in gps_holds],
            "spiked_readings_seen": len(spiked),
            "spiked_readings_rejected": spiked.count("rejected"),
            "roboteq_minus_answers": minus,
            "roboteq_answering_again": both.count("RoboteQ answering again"),
            "compass_port_back": both.count("Compass port back"),
            "restart_resumed_at_item": resumed_at,
        },
        "failsafe_events": {"triggered": dict(failsafes), "cleared": dict(cleared)},
        "reached": {"before_kill": reached(t1), "after_restart": reached(t2),
                    "before_kill_not_in_log": lost_in_flush},
        "log": {"recovered_messages": n_recovered, "last_robot_s": last_robot_s,
                "last_telemetry_robot_s": last_gps_s, "finished_messages": len(log2)},
        "filter": {"compass": dict(gated),
                   "gps": dict(Counter(kind(d["gps"]) for d in outputs))},
        "final_distance_m": round(d_true, 3),
        "wp_radius_m": radius,
        "data_lost": sum(lost.values()),
        "data_lost_by_kind": lost,
    }
    print(json.dumps(summary, indent=1))
    (tmp_path / "soak.json").write_text(json.dumps(summary, indent=1))

    # Nothing persisted was lost.
    assert sum(lost.values()) == 0, lost
    # The mission completed at the last waypoint, every item reached once, resumed after the
    # restart at the persisted item (not item 1).
    assert d_true <= radius + 0.2, f"the robot ended {d_true:.3f} m from the last waypoint"
    assert persisted >= 2 and resumed_at == persisted, (persisted, resumed_at)
    # Every item reached is in a flight log, but for one the killed run may have reached in
    # its last 500 ms (its last flush): that one is in vehicle.state (the current item after
    # it) and in the bridge's standard error.
    assert set(lost_in_flush) <= set(reached(stderr_before_kill.splitlines())), lost_in_flush
    assert len(lost_in_flush) <= 1, lost_in_flush
    assert sorted(set(reached(t1) + reached(t2) + lost_in_flush)) == list(range(1, len(items))), \
        summary["reached"]
    assert reached(t2) and min(reached(t2)) >= persisted, summary["reached"]
    assert "Mission complete" in t2
    # The killed log: read back, up to within 1 s of wall time of the last telemetry seen.
    assert last_robot_s >= last_gps_s - SPEEDUP * 1.0, (last_robot_s, last_gps_s)
    # Every failsafe that should have triggered did.
    # The dropout: 5 s without a fix, a HOLD from the 1 s timeout to the fix's return (4 s of
    # the world's robot time; the bridge's clock, counting its own steps, may run a little
    # ahead or behind under load: 3.7 to 6.5 s seen). The other GPS-lost holds, if any, are
    # fixes late by 1 s of robot time (0.1 s of wall time) on a loaded machine, resumed at
    # once. Every hold resumed AUTO.
    # 5 s at 10 Hz: 50 epochs (the world counts a dropout in whole epochs).
    assert world_faults["gps_epochs_without_fix"] == 50, world_faults
    # Each failsafe the faults call for is a logged event, and each one triggered was cleared
    # (the mission went on); the ground station's heartbeats, the battery and the fence were
    # never at fault, so their failsafes never triggered.
    assert failsafes["gps"] >= 1 and failsafes["compass"] >= 1, failsafes
    assert failsafes["motors"] >= 1, failsafes  # the RoboteQ's rejected commands: stop
    assert all(cleared[k] >= 1 for k in failsafes), (failsafes, cleared)
    assert not set(failsafes) & {"gcs", "battery_low", "battery_critical", "fence"}, failsafes
    assert len(long_gps_holds) == 1 and long_gps_holds[0] <= 10.0, gps_holds
    assert summary["recoveries"]["resumed_auto"] == len(holds1) + len(holds2), both
    # The spike: 5 readings 40 degrees off; those the bridge took (it keeps the latest per
    # step) were all refused by the filter's innovation gate.
    assert world_faults["compass_readings_spiked"] == 5, world_faults
    assert 3 <= len(spiked) <= 5 and spiked.count("rejected") == len(spiked), spiked
    assert world_faults["roboteq_rejected"] == 3 and world_faults["roboteq_pending"] == 0
    assert minus == 3, minus
    assert any(re.match(r"RoboteQ: !M -?\d+ -?\d+ rejected \(-\), motors stopped", t)
               for t in both), both
    assert summary["recoveries"]["roboteq_answering_again"] >= 1
    assert any(t.startswith("Compass port lost") for t in both), both
    # 3 s of robot time without the compass: past its 1 s timeout, a HOLD, resumed.
    assert any(what == "compass lost" for what, _ in holds1 + holds2), holds1 + holds2
    assert summary["recoveries"]["compass_port_back"] >= 1
    # The loss was real: about 30% each way, some datagrams held back each way, and the
    # vehicle's dense telemetry reordered.
    loss = proxy.summary()
    for d in ("up", "down"):
        assert loss[d]["dropped"] > 0.2 * loss[d]["in"] and loss[d]["held"] > 0, loss
    assert loss["down"]["reordered"] > 0, loss

