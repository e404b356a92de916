"""A log downloaded by MAVLink FTP over a link as slow as a 57600-baud telemetry radio:
nothing of it is lost, and the telemetry keeps coming while it downloads.

`tramline run` listens on TCP (`tcpin:127.0.0.1:PORT`); the test plays a radio bridge on the
other end: it reads the robot's bytes at 5760 bytes/s (57600 baud, 8N1) through a small
receive buffer, as a radio modem with flow control takes them, and passes them to the ground
station; the ground station's bytes go the other way at once. The ground station is
pymavlink's own MAVFTP client (`pymavlink.mavftp`, the one MAVProxy uses) on UDP behind the
bridge. While it fetches a 48 kB file from `logs/`, the test times every HEARTBEAT that
leaves the bridge.

The radio runs in a process of its own, as the hardware would: in a thread beside pymavlink's
parser it waited for the interpreter's lock and carried half its rate on a slower machine.

(A pseudo-terminal cannot stand in for the serial port here: its kernel buffer holds 20 kB
and reports none of it through TIOCOUTQ, which a USB serial adapter does.)
"""

import multiprocessing
import os
import socket
import subprocess
import threading
import time

from pymavlink import mavutil
from pymavlink.mavftp import MAVFTP

from conftest import free_port

BYTES_PER_S = 5760
HOME = "36.94,30.84"


class _RadioLink:
    """Bytes from the robot's TCP link to a UDP ground station at the radio's rate; back at
    once."""

    def __init__(self, robot_port: int, gcs_port: int):
        self.tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # A radio modem's buffer is a few kB: so is this one (the kernel doubles it).
        self.tcp.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
        deadline = time.monotonic() + 30
        while True:
            try:
                self.tcp.connect(("127.0.0.1", robot_port))
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self.gcs = ("127.0.0.1", gcs_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.stop = threading.Event()
        self.parser = mavutil.mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.heartbeats = []  # time each HEARTBEAT left the radio
        self.threads = [threading.Thread(target=self.down, daemon=True),
                        threading.Thread(target=self.up, daemon=True)]

    def start(self):
        for t in self.threads:
            t.start()
        return self

    def down(self):
        chunk = 64  # bytes a radio frame carries at a time
        next_t = time.monotonic()
        pending = b""
        while not self.stop.is_set():
            if not pending:
                try:
                    pending = self.tcp.recv(chunk)
                except OSError:
                    return
                if not pending:
                    return
            piece, pending = pending[:chunk], pending[chunk:]
            next_t = max(next_t, time.monotonic()) + len(piece) / BYTES_PER_S
            time.sleep(max(0.0, next_t - time.monotonic()))
            now = time.monotonic()
            for m in self.parser.parse_buffer(piece) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    self.heartbeats.append(now)
            self.sock.sendto(piece, self.gcs)

    def up(self):
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            self.tcp.sendall(data)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=2)
        self.sock.close()
        self.tcp.close()


def _radio_process(robot_port: int, gcs_port: int, conn) -> None:
    """The radio's process: runs until the parent says stop, then sends back the heartbeats'
    times (CLOCK_MONOTONIC, the same in every process)."""
    link = _RadioLink(robot_port, gcs_port).start()
    conn.send("up")
    conn.recv()
    link.close()
    conn.send(link.heartbeats)


class Radio:
    """The radio in a process of its own (see the module's doc): the same start/close and
    heartbeat times as the link it runs."""

    def __init__(self, robot_port: int, gcs_port: int):
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_radio_process, args=(robot_port, gcs_port, child),
                                   daemon=True)
        self.heartbeats = []

    def start(self):
        self.process.start()
        if not self.conn.poll(40) or self.conn.recv() != "up":
            raise RuntimeError("the radio process did not connect")
        return self

    def close(self):
        """Stops the radio; its heartbeat times come back (an AssertionError if they do not)."""
        if not self.process.is_alive():
            return
        self.conn.send("stop")
        reported = self.conn.poll(10)
        if reported:
            self.heartbeats = self.conn.recv()
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
        assert reported, "the radio process did not report its heartbeats"


def largest_gap(times, start, end):
    inside = [t for t in times if start <= t <= end]
    assert len(inside) >= 2, f"{len(inside)} heartbeats during the download"
    return max(b - a for a, b in zip(inside, inside[1:]))


def stop_process(p):
    p.terminate()
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)


def test_a_download_over_a_slow_radio_loses_nothing_and_telemetry_keeps_coming(
        tramline_bin, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    payload = os.urandom(48_000)
    (logs / "field.bin").write_bytes(payload)
    robot_port = free_port(socket.SOCK_STREAM)
    port = free_port()
    log = open(tmp_path / "tramline.log", "w")
    bridge = subprocess.Popen(
        [str(tramline_bin), "run", "--home", HOME,
         "--mavlink", f"tcpin:127.0.0.1:{robot_port}",
         "--state-dir", str(tmp_path / "state"), "--log-dir", str(logs)],
        stdout=log, stderr=log)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    radio = None
    try:
        radio = Radio(robot_port, port).start()
        assert gcs.wait_heartbeat(timeout=30), "no heartbeat through the radio"
        # The telemetry's pace before the download.
        time.sleep(6)
        t0 = time.monotonic()
        ftp = MAVFTP(gcs, gcs.target_system, gcs.target_component)
        ftp.ftp_settings.burst_read_size = 239
        out = tmp_path / "got.bin"
        assert ftp.cmd_get(["logs/field.bin", str(out)]).error_code == 0
        ret = ftp.process_ftp_reply("OpenFileRO", timeout=120)
        t1 = time.monotonic()
        radio.close()
        assert ret.error_code == 0, ret
        got = out.read_bytes()
        assert got == payload, f"{len(got)} of {len(payload)} bytes, or different ones"
        took = t1 - t0
        gap = largest_gap(radio.heartbeats, t0, t1)
        print(f"FTP over a 57600-baud radio: {len(payload)} bytes in {took:.1f} s "
              f"({len(payload) / took:.0f} B/s of {BYTES_PER_S}); largest heartbeat gap "
              f"meanwhile {gap:.2f} s; {len([t for t in radio.heartbeats if t0 <= t <= t1])} "
              "heartbeats")
        # The radio's rate bounds the download: 48 kB of data in 262-byte frames is at least
        # 8.4 s; the link carries telemetry beside it.
        assert took >= len(payload) / BYTES_PER_S
        # The robot sends a heartbeat every second; one waits behind at most four FTP frames,
        # 1 kB in the kernel and the radio's 4 kB (about 1.1 s here). Unpaced, a burst went
        # into the link at once and the heartbeats stopped for 7 s.
        assert gap < 3.0, f"the heartbeats stopped for {gap:.2f} s during the download"
    finally:
        gcs.close()
        stop_process(bridge)
        if radio is not None:
            radio.close()
        log.close()
