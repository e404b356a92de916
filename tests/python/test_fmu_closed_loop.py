"""Closed loop in fmpy: the controller FMU, given the one-line field's plan as its
`mission_file`, and the plant FMU drive it to within the arrival radius, on exactly the
trajectory `tramline sim --lines 1` drives for the same seed and step — through FMU2Slave
(FMI 2.0) and through FMU3Slave (FMI 3.0). And two pairs in one process, stepping different
scenarios, each give their own reference."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "fmu" / "examples"))

from container import mission_home  # noqa: E402
from tramline_master import Fmu, drive_mission  # noqa: E402

DT = 0.1


def reference(tramline_bin, tmp_path, seed, bearing=0.0):
    """`tramline sim --lines 1`: its tracks.csv rows and its line's exact ends (the GeoJSON
    reference line carries them at full precision)."""
    out = tmp_path / f"sim-{seed}-{bearing}"
    subprocess.run(
        [str(tramline_bin), "sim", "--lines", "1", "--seed", str(seed), "--bearing",
         str(bearing), "--out", str(out), "--json"],
        check=True, capture_output=True,
    )
    rows = list(csv.DictReader(open(out / "tracks.csv")))
    geo = json.load(open(out / "tracks.geojson"))
    line = next(f for f in geo["features"] if f["properties"]["kind"] == "reference")
    (lon0, lat0), (lon1, lat1) = line["geometry"]["coordinates"]
    report = json.load(open(out / "report.json"))
    # The geojson's track holds the ticks on a line only, in order: pair them with those rows.
    coords = [c for f in geo["features"] if f["properties"]["kind"] == "track"
              for c in f["geometry"]["coordinates"]]
    on_line = [row for row in rows if row["line"] != ""]
    assert len(on_line) == len(coords), (len(on_line), len(coords))
    for row, (lon, lat) in zip(on_line, coords):
        row["true_lon_exact"], row["true_lat_exact"] = lon, lat
    return rows, (lat0, lon0), (lat1, lon1), report


def plan(tramline_bin, tmp_path, bearing):
    """The one-line field's plan, as `tramline sim --lines 1` drives it."""
    path = tmp_path / f"line-{bearing}.plan"
    subprocess.run([str(tramline_bin), "mission", "field", "--lines", "1", "--bearing",
                    str(bearing), "--out", str(path)], check=True, capture_output=True)
    return path


def couple(fmu_dir, suffix, mission, start, seed, bearing, name=""):
    ctrl = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu", name="controller" + name)
    plant = Fmu(fmu_dir / f"tramline_plant{suffix}.fmu", name="plant" + name)
    ctrl.set_string("mission_file", str(mission))
    plant.set("origin_lat_deg", start[0])
    plant.set("origin_lon_deg", start[1])
    plant.set("initial_heading_deg", (bearing + 20.0) % 360.0)  # tramline sim's start offset
    plant.set("seed", seed)
    plant.set("terrain", 0)  # line 1 of the paper's plan is rough
    ctrl.init()
    plant.init()
    return ctrl, plant


def recorder(ctrl, plant, track):
    def on_tick(tick, t):
        track.append({
            "time_s": t,
            "true_east_m": plant.get("true_east_m"),
            "true_north_m": plant.get("true_north_m"),
            "true_heading_deg": plant.get("true_heading_deg"),
            "true_lat_deg": plant.get("true_lat_deg"),
            "true_lon_deg": plant.get("true_lon_deg"),
            "left_mps": ctrl.get("left_wheel_speed_mps"),
            "right_mps": ctrl.get("right_wheel_speed_mps"),
            "left_cmd": ctrl.get("left_motor_cmd"),
            "right_cmd": ctrl.get("right_motor_cmd"),
            "state": ctrl.get("state"),
        })
    return on_tick


def compare(track, rows):
    """Max differences of the FMU track from tracks.csv (printed to 6 decimals)."""
    assert len(track) == len(rows), f"{len(track)} ticks through the FMUs, {len(rows)} in tramline sim"
    worst = {"pos": 0.0, "heading": 0.0, "speed": 0.0, "exact_latlon_mismatches": 0}
    for got, want in zip(track, rows):
        # tracks.geojson carries the true positions at full precision: they must be the same
        # numbers, bit for bit.
        if "true_lat_exact" in want and (got["true_lat_deg"], got["true_lon_deg"]) != (
            want["true_lat_exact"], want["true_lon_exact"]
        ):
            worst["exact_latlon_mismatches"] += 1
        assert f"{got['time_s']:.2f}" == want["time_s"]
        assert got["state"] == int(want["state"]), want["time_s"]
        assert (got["left_cmd"], got["right_cmd"]) == (int(want["left_cmd"]), int(want["right_cmd"]))
        d = math.hypot(got["true_east_m"] - float(want["true_east_m"]),
                       got["true_north_m"] - float(want["true_north_m"]))
        worst["pos"] = max(worst["pos"], d)
        dh = abs((got["true_heading_deg"] - float(want["true_heading_deg"]) + 180) % 360 - 180)
        worst["heading"] = max(worst["heading"], dh)
        for k in ("left_mps", "right_mps"):
            worst["speed"] = max(worst["speed"], abs(got[k] - float(want[k])))
    return worst


@pytest.mark.parametrize("suffix", ["", "_fmi3"], ids=["fmi2", "fmi3"])
def test_closed_loop_drives_the_line_on_tramline_sims_trajectory(fmu_dir, tramline_bin, tmp_path, suffix):
    seed = 4
    rows, start, end, report = reference(tramline_bin, tmp_path, seed)
    mission = plan(tramline_bin, tmp_path, 0.0)
    ctrl, plant = couple(fmu_dir, suffix, mission, mission_home(mission), seed, 0.0)
    track = []
    done = drive_mission(ctrl, plant, DT, 2000, recorder(ctrl, plant, track))
    worst = compare(track, rows)
    # tracks.csv prints metres and m/s with 6 decimals: equal to that rounding (5e-7), i.e.
    # the same numbers (fmu/tests/closed_loop.rs checks the bits).
    print(f"{suffix or '_fmi2'}: {len(track)} ticks, max |Δposition| {worst['pos']:.2e} m, "
          f"max |Δheading| {worst['heading']:.2e}°, max |Δspeed| {worst['speed']:.2e} m/s "
          f"(tracks.csv, 6 decimals); true lat/lon equal to tracks.geojson's bit for bit in "
          f"{len(track) - worst['exact_latlon_mismatches']}/{len(track)} ticks")
    assert worst["pos"] < 1e-6 and worst["heading"] < 1e-6 and worst["speed"] < 1e-6, worst
    assert worst["exact_latlon_mismatches"] == 0, worst
    # Arrived: within the arrival radius of the line's end, stopped, after about 30 s.
    # The last waypoint is a stop: it counts as reached at half the radius.
    ctrl_radius = ctrl.get("arrival_radius_m")
    east, north = plant.get("true_east_m"), plant.get("true_north_m")
    # The line runs 30 m north from the plant's origin (its start).
    dist = math.hypot(east, north - 30.0)
    print(f"{suffix or '_fmi2'}: arrived {dist:.3f} m from the end (radius {ctrl_radius} m; "
          f"tramline sim: {report['summary']['final_distance_to_target_m']:.3f} m) at t = {done * DT:.1f} s")
    assert dist < ctrl_radius
    # (0, 30) is the plan's line end up to its 7-decimal degrees (about 1 cm); the positions
    # were compared bit for bit above.
    assert abs(dist - report["summary"]["final_distance_to_target_m"]) < 0.01
    assert ctrl.get("mission_complete") and ctrl.get("arrived") and ctrl.get("state") == 3
    assert ctrl.get("mission_item") == 3  # past the last item (2): complete
    assert ctrl.get("left_wheel_speed_mps") == 0.0 == ctrl.get("right_wheel_speed_mps")
    assert 25.0 < done * DT < 60.0
    assert not [m for m in ctrl.messages + plant.messages if m[0] >= 2], ctrl.messages + plant.messages
    ctrl.close()
    plant.close()


def test_two_pairs_in_one_process_step_different_scenarios_independently(fmu_dir, tramline_bin, tmp_path):
    rows_a, sa, ea, _ = reference(tramline_bin, tmp_path, 2, 0.0)
    rows_b, sb, eb, _ = reference(tramline_bin, tmp_path, 3, 90.0)
    # Both pairs from the same extracted FMUs: the same library loaded once, four instances.
    ma, mb = plan(tramline_bin, tmp_path, 0.0), plan(tramline_bin, tmp_path, 90.0)
    ca, pa = couple(fmu_dir, "", ma, mission_home(ma), 2, 0.0, "A")
    cb, pb = couple(fmu_dir, "", mb, mission_home(mb), 3, 90.0, "B")
    ta, tb = [], []
    rec_a, rec_b = recorder(ca, pa, ta), recorder(cb, pb, tb)
    from tramline_master import exchange
    n = min(len(rows_a), len(rows_b))
    for tick in range(n):
        t = tick * DT
        exchange(ca, pa)
        exchange(cb, pb)
        rec_a(tick, t)
        rec_b(tick, t)
        if tick + 1 < n:
            for f in (ca, cb, pa, pb):
                f.step(t, DT)
    wa = compare(ta, rows_a[:n])
    wb = compare(tb, rows_b[:n])
    assert wa["pos"] < 1e-6 and wb["pos"] < 1e-6, (wa, wb)
    assert wa["exact_latlon_mismatches"] == 0 == wb["exact_latlon_mismatches"], (wa, wb)
    # One drove north, the other east.
    assert ta[-1]["true_north_m"] > 20 and abs(ta[-1]["true_east_m"]) < 1
    assert tb[-1]["true_east_m"] > 20 and abs(tb[-1]["true_north_m"]) < 1
    for f in (ca, cb, pa, pb):
        f.close()
