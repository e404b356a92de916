"""ArduPilot Rover's own autotest missions (tests/data/ardupilot/, sources in SOURCES), flown by
`tramline run` in deterministic SITL from the file to "Mission complete", item by item against
what the file says: every navigation item reached in order, the speed items capped to what the
robot can do, the loiter-turns item (not a Rover command) skipped by name, a waypoint at 0,0
taken as where the robot is (never 0° N 0° E), RTL back home."""

import json
import math
import re
import subprocess
from pathlib import Path

from mcap.reader import make_reader

from conftest import free_port

DATA = Path(__file__).resolve().parents[1] / "data" / "ardupilot"


def truth(work):
    """The simulated robot's true positions (`/sim/truth` of the run's log), east/north m."""
    log = next((work / "logs").glob("run-*.mcap"))
    with open(log, "rb") as f:
        return [(d["east_m"], d["north_m"]) for d in
                (json.loads(m.data) for _, c, m in make_reader(f).iter_messages(topics=["/sim/truth"]))]


def fly(tramline_bin, name, work, report=True):
    work.mkdir(parents=True, exist_ok=True)
    cmd = [str(tramline_bin), "run", "--sitl", "direct", "--mission", str(DATA / name),
           "--seed", "3", "--auto-start", "--exit-on-complete", "--speedup", "max",
           "--state-dir", str(work / "state"), "--log-dir", str(work / "logs"),
           "--mavlink", f"udpout:127.0.0.1:{free_port()}"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    logs = sorted((work / "logs").glob("run-*.mcap"))
    assert len(logs) == 1, logs
    if not report:
        return done.stderr, None
    r = subprocess.run([str(tramline_bin), "report", str(logs[0]), "--out", str(work / "report"),
                        "--json"], check=True, capture_output=True, text=True, timeout=300)
    return done.stderr, json.loads(r.stdout)


def items(name):
    rows = [l.split("\t") for l in (DATA / name).read_text().splitlines()[1:] if l.strip()]
    return [(int(r[0]), int(r[3])) for r in rows]


def reached(stderr):
    return [int(n) for n in re.findall(r"Reached waypoint #(\d+)", stderr)]


def test_drive_mission_rover1(tramline_bin, tmp_path):
    stderr, report = fly(tramline_bin, "rover1.txt", tmp_path)
    nav = [seq for seq, command in items("rover1.txt") if command == 16 and seq > 0]
    assert len(nav) == 16
    assert reached(stderr) == nav, stderr[-3000:]
    assert "Mission complete" in stderr
    # DO_CHANGE_SPEED 5 m/s (items 1 and 11) is more than the robot's 1.51 m/s: capped, said.
    for seq in (1, 11):
        assert re.search(rf"Item #{seq}: speed 5\.00 m/s capped to 1\.51", stderr), stderr[-3000:]
    # NAV_LOITER_TURNS is not a Rover command.
    assert "Skipping item #19: command 18 not supported" in stderr
    assert report["summary"]["completed"]
    assert report["summary"]["final_distance_to_target_m"] < 0.2


def test_end_mission_waypoint_at_zero_zero_is_here(tramline_bin, tmp_path):
    # (no leg is driven, so there are no lines to report: the log's truth tells)
    stderr, _ = fly(tramline_bin, "end-mission.txt", tmp_path, report=False)
    assert "Item #1 at 0,0: the current position" in stderr, stderr[-3000:]
    assert reached(stderr) == [1]
    assert "Mission complete" in stderr
    assert "TL_MAX_LEG" not in stderr
    # It never set off towards 0° N 0° E: it stayed at home.
    track = truth(tmp_path)
    assert track and max(math.hypot(e, n) for e, n in track) < 0.05, track[-1]


def test_drive_rtl(tramline_bin, tmp_path):
    stderr, report = fly(tramline_bin, "rtl.txt", tmp_path)
    assert reached(stderr) == [1, 2, 3], stderr[-3000:]
    assert "Mission complete" in stderr
    # The last leg is the RTL's: it ends at home.
    assert report["summary"]["final_distance_to_target_m"] < 0.2
