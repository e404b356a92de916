"""The FMI 3.0 pair wired into one container FMU (fmu/examples/container.py): fmpy validates
it, and a plain simulate_fmu runs the closed loop on `tramline sim`'s trajectory."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import fmpy
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "fmu" / "examples"))

from container import build  # noqa: E402


def test_the_container_fmu_drives_the_line_on_tramline_sims_trajectory(fmu_dir, tramline_bin, tmp_path):
    fmu = build(fmu_dir, tmp_path / "tramline_closed_loop_fmi3.fmu")
    assert validate_fmu(str(fmu)) == []
    subprocess.run([str(tramline_bin), "sim", "--lines", "1", "--seed", "6", "--out",
                    str(tmp_path / "sim")], check=True, capture_output=True)
    rows = list(csv.DictReader(open(tmp_path / "sim" / "tracks.csv")))
    geo = json.load(open(tmp_path / "sim" / "tracks.geojson"))
    (lon0, lat0), (lon1, lat1) = geo["features"][0]["geometry"]["coordinates"]
    start = {
        "controller.line_start_lat_deg": lat0, "controller.line_start_lon_deg": lon0,
        "controller.line_end_lat_deg": lat1, "controller.line_end_lon_deg": lon1,
        "plant.origin_lat_deg": lat0, "plant.origin_lon_deg": lon0, "plant.seed": 6,
    }
    stop = float(rows[-1]["time_s"])
    r = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=0.1, start_values=start)
    assert len(r) == len(rows), (len(r), len(rows))
    worst = 0.0
    for got, want in zip(r, rows):
        assert abs(got["time"] - float(want["time_s"])) < 1e-9
        assert got["controller.state"] == int(want["state"]), want["time_s"]
        worst = max(worst, math.hypot(got["plant.true_east_m"] - float(want["true_east_m"]),
                                      got["plant.true_north_m"] - float(want["true_north_m"])))
    print(f"container: {len(r)} samples, max |Δposition| {worst:.2e} m against tracks.csv")
    assert worst < 1e-6
    last = r[-1]
    assert last["controller.state"] == 4 and last["controller.arrived"]
    assert math.hypot(last["plant.true_east_m"], last["plant.true_north_m"] - 30.0) < 0.2
