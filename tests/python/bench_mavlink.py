"""Benchmarks of `tramline run` (issue 5's targets), not a test: run it by hand.

    cargo build --release
    target/pyenv/bin/python tests/python/bench_mavlink.py target/release/tramline upload
    target/pyenv/bin/python tests/python/bench_mavlink.py target/release/tramline idle [SECONDS]
    target/pyenv/bin/python tests/python/bench_mavlink.py target/release/tramline ticks [ROUNDS]

`upload`: wall time of a 500-item mission upload from pymavlink over loopback, five runs, and
the download checked back. `idle`: CPU share of one core and peak RSS of `tramline run` in
real-time SITL with its default links and no ground station, over 60 s (targets: under 2 % and
under 20 MB). `ticks`: the control tick's latency (from the instant a 10 Hz tick is due to its
wheel command handed to the motors, as `tramline run` prints it at exit) in real-time SITL
while a ground station keeps a 100-item mission upload and 50 PARAM_SETs in flight, ROUNDS
times (default 20): every write of params.parm and mission.plan is an fsync. Every process
started is stopped; loopback only.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mavlink_helpers import HOME, Bridge, mavlink, offset, waypoint  # noqa: E402


def upload(binary: Path) -> None:
    tmp = Path(tempfile.mkdtemp())
    b = Bridge(binary, tmp / "state", speedup=1.0)
    b.start()
    try:
        items = [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL)] + [
            waypoint(i, *offset(i * 0.5, (i % 2) * 3.0)) for i in range(1, 500)
        ]
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            ack = b.upload(items)
            times.append(time.perf_counter() - t0)
            if ack.type != 0:
                raise SystemExit(f"upload refused: {ack}")
        got = b.download()
        if len(got) != 500:
            raise SystemExit(f"downloaded {len(got)} items, not 500")
    finally:
        b.stop()
    print("500-item upload, s:", " ".join(f"{t:.3f}" for t in times),
          f"median {sorted(times)[2]:.3f}")


def idle(binary: Path, seconds: float) -> None:
    tmp = Path(tempfile.mkdtemp())
    p = subprocess.Popen([str(binary), "run", "--state-dir", str(tmp / "state")],
                         stderr=subprocess.DEVNULL)
    try:
        time.sleep(2)

        def ticks() -> int:
            f = open(f"/proc/{p.pid}/stat").read().split(")")[1].split()
            return int(f[11]) + int(f[12])

        t0, c0 = time.time(), ticks()
        time.sleep(seconds)
        t1, c1 = time.time(), ticks()
        status = open(f"/proc/{p.pid}/status").read().splitlines()
        hwm = next(line for line in status if line.startswith("VmHWM")).split()[1]
    finally:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
    hz = os.sysconf("SC_CLK_TCK")
    print(f"CPU {100 * (c1 - c0) / hz / (t1 - t0):.2f} % of one core over {t1 - t0:.0f} s; "
          f"peak RSS {int(hwm) / 1024:.1f} MB")


def ticks(binary: Path, rounds: int) -> None:
    tmp = Path(tempfile.mkdtemp())
    b = Bridge(binary, tmp / "state", speedup=1.0)
    b.start()
    try:
        items = [waypoint(0, *HOME, frame=mavlink.MAV_FRAME_GLOBAL)] + [
            waypoint(i, *offset(i * 0.5, (i % 2) * 3.0)) for i in range(1, 100)
        ]
        for r in range(rounds):
            # 50 PARAM_SETs back to back, then the upload while their answers come.
            for k in range(50):
                b.conn.mav.param_set_send(1, 1, b"WP_SPEED", 1.0 + (r * 50 + k) % 7 * 0.01,
                                          mavlink.MAV_PARAM_TYPE_REAL32)
            ack = b.upload(items)
            if ack is None or ack.type != 0:
                raise SystemExit(f"upload refused: {ack}")
        time.sleep(1.0)
    finally:
        b.proc.send_signal(signal.SIGINT)
        b.proc.wait(timeout=20)
        b.stop()
    line = next((l for l in b.log.read_text().splitlines() if "control tick latency" in l), None)
    print(line or "no latency line in the log")


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[2] not in ("upload", "idle", "ticks"):
        raise SystemExit(__doc__)
    binary = Path(sys.argv[1])
    if sys.argv[2] == "upload":
        upload(binary)
    elif sys.argv[2] == "ticks":
        ticks(binary, int(sys.argv[3]) if len(sys.argv) > 3 else 20)
    else:
        idle(binary, float(sys.argv[3]) if len(sys.argv) > 3 else 60.0)
