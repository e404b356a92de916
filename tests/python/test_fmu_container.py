"""The FMI 3.0 pair wired into one container FMU (fmu/examples/container.py --mission): fmpy
validates it, and a plain `fmpy simulate`, with no start values, drives the whole mission on
`tramline sim`'s trajectory for the same field."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import fmpy
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "fmu" / "examples"))

from container import build  # noqa: E402


def test_the_container_fmu_drives_the_whole_mission_on_tramline_sims_trajectory(
        fmu_dir, tramline_bin, tmp_path):
    field = ["--lines", "2", "--length", "10"]
    plan = tmp_path / "two.plan"
    subprocess.run([str(tramline_bin), "mission", "field", *field, "--out", str(plan)],
                   check=True, capture_output=True)
    fmu = build(fmu_dir, tmp_path / "tramline_closed_loop_fmi3.fmu", plan)
    assert validate_fmu(str(fmu)) == []
    # The plant's default seed is 1, as tramline sim's.
    subprocess.run([str(tramline_bin), "sim", *field, "--seed", "1", "--out",
                    str(tmp_path / "sim")], check=True, capture_output=True)
    rows = list(csv.DictReader(open(tmp_path / "sim" / "tracks.csv")))
    stop = float(rows[-1]["time_s"])
    # The command-line tool, as a user runs it: no start values at all.
    out = tmp_path / "container.csv"
    subprocess.run([str(Path(sys.executable).parent / "fmpy"), "simulate", str(fmu),
                    "--stop-time", str(stop + 5.0), "--output-interval", "0.1",
                    "--output-file", str(out)], check=True, capture_output=True, text=True,
                   timeout=300)
    r = list(csv.DictReader(open(out)))
    assert len(r) >= len(rows), (len(r), len(rows))
    worst = 0.0
    for got, want in zip(r, rows):
        assert abs(float(got["time"]) - float(want["time_s"])) < 1e-9
        assert int(got["controller.state"]) == int(want["state"]), want["time_s"]
        worst = max(worst, math.hypot(float(got["plant.true_east_m"]) - float(want["true_east_m"]),
                                      float(got["plant.true_north_m"]) - float(want["true_north_m"])))
    print(f"container: {len(rows)} samples to the mission's end, max |Δposition| {worst:.2e} m "
          f"against tracks.csv")
    assert worst < 1e-6
    # Complete at the sim's last step, and stays so, stopped.
    done = next(k for k, g in enumerate(r) if g["controller.mission_complete"] == "True")
    assert done == len(rows) - 1, (done, len(rows))
    last = r[-1]
    assert float(last["controller.left_wheel_speed_mps"]) == 0.0
    assert int(last["controller.mission_item"]) == 5  # past the last of the 4 waypoints
    # Ended on the second line's end: 0.70 m east of home.
    assert math.hypot(float(last["plant.true_east_m"]) - 0.70, float(last["plant.true_north_m"])) < 0.2
    # And validated by fmpy's simulate_fmu too, the mission's parameter read back.
    res = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.1,
                            output=["controller.mission_item"])
    assert len(res) == 11
