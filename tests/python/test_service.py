"""`tramline run` under systemd's service protocol (the Debian package's `Type=notify` unit,
bridge/packaging/tramline.service): READY=1 once the links are up, WATCHDOG=1 from the control
loop at least every half of WATCHDOG_USEC, STOPPING=1 on SIGTERM. The test plays systemd: it
binds the notification socket and sets NOTIFY_SOCKET and WATCHDOG_USEC, as systemd does for
the service it starts; and a robot.toml with `sitl = true` (what the package ships) flies the
simulated robot."""

import os
import signal
import socket
import subprocess
import time

from conftest import ROOT, free_port
from mavlink_helpers import Bridge, mavlink, small_mission


def datagrams(sock, until, deadline):
    """Every datagram on sock until one contains `until` or the deadline passes, with its time."""
    got = []
    while time.monotonic() < deadline:
        try:
            data = sock.recv(4096).decode()
        except socket.timeout:
            continue
        got.append((time.monotonic(), data))
        if until in data:
            break
    return got


def test_ready_watchdog_and_stopping_reach_systemd(tramline_bin, tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="1000000")
    env.pop("WATCHDOG_PID", None)
    log = open(tmp_path / "run.log", "wb")
    proc = subprocess.Popen(
        [str(tramline_bin), "run", "--state-dir", str(tmp_path / "state"), "--no-log",
         "--mavlink", f"udpin:127.0.0.1:{free_port()}"],
        env=env, stdout=log, stderr=log)
    try:
        start = time.monotonic()
        ready = datagrams(sock, "READY=1", start + 30)
        assert ready and "READY=1" in ready[-1][1], (ready, (tmp_path / "run.log").read_text())
        # Watchdog pings for 3 s: about every 0.5 s (half of WATCHDOG_USEC).
        pings = [t for t, d in datagrams(sock, "never", time.monotonic() + 3.0)
                 if d == "WATCHDOG=1\n"]
        assert 4 <= len(pings) <= 8, pings
        gaps = [b - a for a, b in zip(pings, pings[1:])]
        assert max(gaps) < 1.0, gaps  # never as late as the watchdog's own interval
        proc.send_signal(signal.SIGTERM)
        stopping = datagrams(sock, "STOPPING=1", time.monotonic() + 10)
        assert stopping and "STOPPING=1" in stopping[-1][1], stopping
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
        sock.close()


def test_without_systemd_nothing_is_sent_and_the_run_is_unchanged(tramline_bin, tmp_path):
    # No NOTIFY_SOCKET: nothing to tell, no warning about it.
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
    proc = subprocess.Popen(
        [str(tramline_bin), "run", "--state-dir", str(tmp_path / "state"), "--no-log",
         "--mavlink", f"udpin:127.0.0.1:{free_port()}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(2.0)
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=10)[0].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, out
    assert "telling systemd" not in out, out


def packaged_robot_toml(tmp_path):
    """bridge/robot.toml as tests/dist.sh packages it: `sitl = true`."""
    text = (ROOT / "bridge" / "robot.toml").read_text()
    assert "\nsitl = false\n" in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace("\nsitl = false\n", "\nsitl = true\n"))
    return path


def test_a_robot_toml_with_sitl_true_flies_the_simulated_robot(tramline_bin, tmp_path):
    # The ports it names (/dev/tramline/*) do not exist here: with sitl = true they are left
    # alone, and a --speedup is allowed as for any SITL run.
    b = Bridge(tramline_bin, tmp_path / "state",
               extra=["--config", str(packaged_robot_toml(tmp_path)), "--no-log"]).start()
    try:
        assert b.fly(small_mission()) == [
            "Reached waypoint #1", "Reached waypoint #2", "Reached waypoint #3"]
    finally:
        code = b.stop()
    assert code == 0
    log = b.log.read_text()
    assert "SITL robot through the drivers" in log, log
    assert "/dev/tramline" not in log, log


def test_check_says_that_a_sitl_robot_toml_leaves_its_ports_alone(tramline_bin, tmp_path):
    done = subprocess.run([str(tramline_bin), "check", "--config",
                           str(packaged_robot_toml(tmp_path)), "--timeout", "0.5"],
                          capture_output=True, text=True, timeout=60)
    # The packaged file names /dev/tramline/*, which this machine does not have: all three fail.
    assert done.returncode == 16 + 1 + 2 + 4, done.stdout + done.stderr
    assert "/dev/tramline/gps" in done.stdout and "FAILED" in done.stdout, done.stdout
    assert "has `sitl = true` in [robot]" in done.stderr, done.stderr
