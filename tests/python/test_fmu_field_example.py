"""fmu/examples/field.py, the fmpy master that drives a field pattern leg by leg, writes the
report.json of `tramline sim` — the same keys and, for the same scenario and seed, the same
numbers."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_field_example_reports_what_tramline_sim_reports(fmu_dir, tramline_bin, tmp_path, fmi):
    args = ["--lines", "3", "--seed", "5"]
    sim = json.loads(subprocess.run(
        [str(tramline_bin), "sim", *args, "--out", str(tmp_path / "sim"), "--json"],
        check=True, capture_output=True, text=True).stdout)
    out = tmp_path / "fmu"
    run = subprocess.run(
        [sys.executable, str(ROOT / "fmu" / "examples" / "field.py"), *args, "--fmi", fmi,
         "--fmu-dir", str(fmu_dir), "--tramline", str(tramline_bin), "--out", str(out)],
        check=True, capture_output=True, text=True)
    assert "3 lines in" in run.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep.keys() == sim.keys()
    assert rep["summary"].keys() == sim["summary"].keys()
    assert [l.keys() for l in rep["lines"]] == [l.keys() for l in sim["lines"]]
    assert rep["summary"]["completed"] and rep["summary"]["lines_completed"] == 3
    assert rep["summary"]["total_points"] == sim["summary"]["total_points"]
    assert rep["summary"]["duration_s"] == pytest.approx(sim["summary"]["duration_s"], abs=1e-9)
    assert rep["summary"]["fault_ticks"] == sim["summary"]["fault_ticks"] == 0
    assert rep["summary"]["gps_mean_of_means_cm"] == pytest.approx(
        sim["summary"]["gps_mean_of_means_cm"], abs=1e-5)
    for a, b in zip(rep["lines"], sim["lines"]):
        assert (a["line"], a["n"], a["terrain"]) == (b["line"], b["n"], b["terrain"])
        assert a["duration_s"] == pytest.approx(b["duration_s"], abs=1e-9)
        # The FMU master recomputes the leg ends from the pattern (nanometres apart from the
        # core's), so the statistics agree to far below a micrometre.
        for k in ("max_xte_cm", "min_xte_cm", "mean_xte_cm", "sd_cm", "se_cm", "rms_cm", "p95_cm"):
            assert a[k] == pytest.approx(b[k], abs=1e-5), (a["line"], k)
            assert a["gps"][k] == pytest.approx(b["gps"][k], abs=1e-5), (a["line"], k)
        assert a["r2"] == pytest.approx(b["r2"], abs=1e-6)
    assert rep["summary"]["final_distance_to_target_m"] == pytest.approx(
        sim["summary"]["final_distance_to_target_m"], abs=1e-6)
    assert rep["summary"]["final_distance_to_target_m"] < 0.2
