"""fmu/examples/sweep.py, the Dask parameter study of whole missions through the FMU pair: a
tiny grid run on a LocalCluster of two workers and run --serial gives the same rows, bit for
bit, writes the table and the plot, and leaves no process behind."""

import csv
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[2]
SWEEP = ROOT / "fmu" / "examples" / "sweep.py"
# 2 deadbands × 2 seeds on a 2-line, 10 m field: four whole missions of about 40 s simulated.
GRID = ["--deadband", "1,3", "--seeds", "1-2", "--lines", "2", "--length", "10"]


def marked(marker):
    """The processes alive whose environment carries `marker` (this test's runs and their children)."""
    found = []
    for p in psutil.process_iter():
        try:
            if p.environ().get("TRAMLINE_SWEEP_TEST") == marker:
                found.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass
    return found


def sweep(tramline_bin, fmu_dir, out, *extra):
    """Runs sweep.py to completion, then waits (5 s at most) until none of the processes it
    started is left; returns its stdout and its rows without the wall time."""
    marker = uuid.uuid4().hex
    run = subprocess.run(
        [sys.executable, str(SWEEP), *GRID, *extra, "--fmu-dir", str(fmu_dir),
         "--tramline", str(tramline_bin), "--out", str(out)],
        capture_output=True, text=True, timeout=120, env={**os.environ, "TRAMLINE_SWEEP_TEST": marker})
    assert run.returncode == 0, run.stderr
    deadline = time.monotonic() + 5
    while marked(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not marked(marker), [p.cmdline() for p in marked(marker)]
    with open(out / "sweep.csv", newline="") as f:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]
    return run.stdout, rows


def test_cluster_and_serial_give_the_same_runs(tramline_bin, fmu_dir, tmp_path):
    out, rows = sweep(tramline_bin, fmu_dir, tmp_path / "cluster", "--workers", "2")
    assert "LocalCluster tcp://127.0.0.1:" in out and "2 workers" in out
    serial_out, serial = sweep(tramline_bin, fmu_dir, tmp_path / "serial", "--serial")
    assert "4 runs (4 completed)" in out and " on 2 cores: " in out and "runs/min per core" in out
    assert "4 runs (4 completed)" in serial_out and " on 1 core: " in serial_out

    assert [(r["deadband_deg"], r["seed"]) for r in rows] == [
        ("1.0", "1"), ("1.0", "2"), ("3.0", "1"), ("3.0", "2")]
    assert all(r["completed"] == "True" and r["lines_completed"] == "2" for r in rows)
    # The CSV keeps floats as repr(): equal text is the same float, bit for bit.
    assert rows == serial
    for a, b in zip(rows, serial):
        assert float(a["mean_of_means_cm"]) == float(b["mean_of_means_cm"])
        assert a["command_digest"] == b["command_digest"]
    # The deadband changes what the controller commands.
    by = {(r["deadband_deg"], r["seed"]): r["command_digest"] for r in rows}
    assert by["1.0", "1"] != by["3.0", "1"] and by["1.0", "2"] != by["3.0", "2"]

    for d in ("cluster", "serial"):
        assert (tmp_path / d / "sweep.png").stat().st_size > 10_000
        assert not list((tmp_path / d).glob(".fmu-*")), "the unzipped FMUs are left behind"


def test_a_bad_list_names_its_flag(tramline_bin, fmu_dir, tmp_path):
    run = subprocess.run(
        [sys.executable, str(SWEEP), "--deadband", "1,x", "--fmu-dir", str(fmu_dir),
         "--tramline", str(tramline_bin), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert "--deadband: 'x' is not a number" in run.stderr
    assert not (tmp_path / "sweep.csv").exists()
