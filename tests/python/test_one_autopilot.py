"""One autopilot, every face: the same mission, seed and law give the same wheel commands, bit
for bit, in `tramline sim --mission`, in deterministic SITL (`tramline run --sitl direct
--auto-start --exit-on-complete --speedup max --defaults P`, its log's `tramline report`) and
in the FMU pair under fmpy in `mission_file` mode (fmu/examples/field.py): the three
`summary.command_digest`s are equal, and so are the reports' figures. Through the drivers
(SITL's default) the run is repeatable too, but not the same: the NMEA and HMR3000 text carry
fewer digits than the simulator's f64 (README, "One autopilot")."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import free_port

ROOT = Path(__file__).resolve().parents[2]
SEED = 7
# The report figures that must agree (the lines' and the summary's).
FIGURES = ["mean_of_means_cm", "mean_r2", "max_xte_cm", "total_points", "gps_mean_of_means_cm",
           "duration_s", "completed", "lines_completed", "final_distance_to_target_m",
           "fault_ticks"]
LINE = ["line", "n", "max_xte_cm", "min_xte_cm", "mean_xte_cm", "sd_cm", "se_cm", "r2",
        "rms_cm", "p95_cm", "duration_s", "terrain"]


@pytest.fixture(scope="module")
def mission(tramline_bin, tmp_path_factory):
    """Three 12 m lines at a bearing of 30°, near Konya (not the paper's field, site or
    bearing), as `tramline mission field` writes them."""
    path = tmp_path_factory.mktemp("mission") / "three.plan"
    subprocess.run([str(tramline_bin), "mission", "field", "--lines", "3", "--length", "12",
                    "--bearing", "30", "--home", "37.87,32.49", "--out", str(path)],
                   check=True, capture_output=True)
    return path


def sim(tramline_bin, mission, law, out):
    r = subprocess.run([str(tramline_bin), "sim", "--mission", str(mission), "--seed", str(SEED),
                        "--guidance", law, "--out", str(out), "--json"],
                       check=True, capture_output=True, text=True, timeout=300)
    return json.loads(r.stdout)


def run(tramline_bin, mission, law, work, direct=True):
    """`tramline run` in deterministic SITL to "Mission complete", then the report of its log."""
    work.mkdir(parents=True, exist_ok=True)
    defaults = work / "law.parm"
    defaults.write_text(f"# the guidance law\nTL_GUIDANCE {['paper', 'pure-pursuit', 'stanley', 'tramline'].index(law)}\n")
    cmd = [str(tramline_bin), "run", "--mission", str(mission), "--seed", str(SEED),
           "--auto-start", "--exit-on-complete", "--speedup", "max", "--defaults", str(defaults),
           "--state-dir", str(work / "state"), "--log-dir", str(work / "logs"),
           "--mavlink", f"udpout:127.0.0.1:{free_port()}"]
    if direct:
        cmd += ["--sitl", "direct"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Mission complete" in done.stderr
    logs = sorted((work / "logs").glob("run-*.mcap"))
    assert len(logs) == 1, logs
    r = subprocess.run([str(tramline_bin), "report", str(logs[0]), "--out", str(work / "report"),
                        "--json"], check=True, capture_output=True, text=True, timeout=300)
    return json.loads(r.stdout)


def fmu(fmu_dir, tramline_bin, mission, law, out, fmi="2"):
    subprocess.run([sys.executable, str(ROOT / "fmu" / "examples" / "field.py"), "--mission",
                    str(mission), "--seed", str(SEED), "--guidance", law, "--fmi", fmi,
                    "--fmu-dir", str(fmu_dir), "--tramline", str(tramline_bin), "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=600)
    return json.loads((out / "report.json").read_text())


@pytest.mark.parametrize("law", ["paper", "tramline"])
def test_sim_sitl_and_the_fmu_pair_give_the_same_commands_bit_for_bit(
        tramline_bin, fmu_dir, mission, tmp_path, law):
    s = sim(tramline_bin, mission, law, tmp_path / "sim")
    r = run(tramline_bin, mission, law, tmp_path / "run")
    f = fmu(fmu_dir, tramline_bin, mission, law, tmp_path / "fmu")
    digests = {k: x["summary"]["command_digest"] for k, x in
               [("sim", s), ("run", r), ("fmu", f)]}
    print(f"{law}: {digests}")
    assert len(digests["sim"]) == 64 and int(digests["sim"], 16) >= 0
    assert digests["run"] == digests["sim"], digests
    assert digests["fmu"] == digests["sim"], digests
    assert s["summary"]["completed"] and s["summary"]["lines_completed"] == 3
    # The SITL log's report measures XTE from the logged truth as the sim does: the same
    # figures, to the last bit.
    for k in FIGURES:
        assert r["summary"][k] == s["summary"][k], k
    for a, b in zip(r["lines"], s["lines"]):
        assert {k: a[k] for k in LINE} == {k: b[k] for k in LINE}
    # The FMU master computes the statistics itself (fmu/examples/field.py): equal to far
    # below a micrometre.
    for k in FIGURES:
        assert f["summary"][k] == pytest.approx(s["summary"][k], abs=1e-6), k
    for a, b in zip(f["lines"], s["lines"]):
        for k in LINE:
            assert a[k] == pytest.approx(b[k], abs=1e-6) if isinstance(b[k], float) else a[k] == b[k], k


def test_through_the_drivers_the_run_repeats_and_says_how_far_it_is_from_direct(
        tramline_bin, mission, tmp_path):
    one = run(tramline_bin, mission, "paper", tmp_path / "a", direct=False)
    two = run(tramline_bin, mission, "paper", tmp_path / "b", direct=False)
    direct = sim(tramline_bin, mission, "paper", tmp_path / "sim")
    assert one["summary"]["command_digest"] == two["summary"]["command_digest"]
    assert one["summary"]["completed"] and one["summary"]["lines_completed"] == 3
    d = one["summary"]["mean_of_means_cm"] - direct["summary"]["mean_of_means_cm"]
    print(f"through the drivers: {one['summary']['mean_of_means_cm']:.4f} cm against "
          f"{direct['summary']['mean_of_means_cm']:.4f} cm direct (Δ {d:+.4f} cm), digest "
          f"{one['summary']['command_digest'][:16]} against {direct['summary']['command_digest'][:16]}")
    assert abs(d) < 0.5
    assert one["summary"]["total_points"] == pytest.approx(direct["summary"]["total_points"], rel=0.05)
