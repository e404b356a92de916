#!/usr/bin/env python3
"""Drive the paper's 18-line field (or any mission, --mission FILE) with the Tramline FMUs
coupled in fmpy, and write the same report.json as `tramline sim` (config, lines[], summary,
with summary.command_digest).

    cargo run --release -p tramline-fmu              # writes target/fmu/*.fmu
    target/pyenv/bin/python fmu/examples/field.py    # or any Python with fmpy 0.3.32
    target/pyenv/bin/python fmu/examples/field.py --mission my.plan --guidance tramline

The controller drives the whole mission itself (its `mission_file` parameter: the field is the
plan `tramline mission field` writes, the mission `tramline sim` drives); the master only
couples the pair, sets the plant's origin to the mission's home, the seed and the law, moves
the plant onto smoother ground from line 10 as the paper's trial did (field only), and records
the true and GPS positions of every tick. Each line's statistics (the paper's Table 2 columns)
are computed with `tramline sim`'s definitions from the controller's own leg outputs, so the
report equals `tramline sim --json`'s (and `tramline sim --mission FILE`'s) number for number,
and its command digest is the same.

With --fmi 3 the FMI 3.0 FMUs are used (FMU3Slave). `run_mission` drives one mission and
returns its report without printing (fmu/examples/sweep.py runs many of them).
"""

import argparse
import hashlib
import json
import math
import struct
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from container import mission_home  # noqa: E402
from tramline_master import Fmu, exchange  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

# WGS84
A = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)


class Enu:
    """The local tangent plane around an origin (east, north metres), as the core's EnuFrame."""

    def __init__(self, lat, lon):
        self.lat, self.lon = lat, lon
        sl, cl = math.sin(math.radians(lat)), math.cos(math.radians(lat))
        so, co = math.sin(math.radians(lon)), math.cos(math.radians(lon))
        self.o = self.ecef(lat, lon)
        self.rot = [[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]]

    @staticmethod
    def ecef(lat, lon, h=0.0):
        sl, cl = math.sin(math.radians(lat)), math.cos(math.radians(lat))
        so, co = math.sin(math.radians(lon)), math.cos(math.radians(lon))
        n = A / math.sqrt(1 - E2 * sl * sl)
        return [(n + h) * cl * co, (n + h) * cl * so, (n * (1 - E2) + h) * sl]

    @staticmethod
    def geodetic(x):
        p = math.hypot(x[0], x[1])
        lon = math.atan2(x[1], x[0])
        lat = math.atan2(x[2], p * (1 - E2))
        h = 0.0
        for _ in range(5):
            n = A / math.sqrt(1 - E2 * math.sin(lat) ** 2)
            h = p / math.cos(lat) - n
            lat = math.atan2(x[2], p * (1 - E2 * n / (n + h)))
        return math.degrees(lat), math.degrees(lon), h

    def to_local(self, lat, lon):
        x = self.ecef(lat, lon)
        d = [x[i] - self.o[i] for i in range(3)]
        r = self.rot
        return (sum(r[0][i] * d[i] for i in range(3)), sum(r[1][i] * d[i] for i in range(3)))

    def to_geodetic(self, east, north):
        up = 0.0
        for _ in range(5):
            local = (east, north, up)
            x = [self.o[i] + sum(self.rot[k][i] * local[k] for k in range(3)) for i in range(3)]
            lat, lon, h = self.geodetic(x)
            if abs(h) < 1e-6:
                break
            up -= h
        return lat, lon


def is_paper_field(lines):
    """True when `lines` (local (start, end) pairs in driving order) are the paper's field, as
    `tramline report` and `tramline sim` decide it: at most 18 lines of 30 m (within 1 m), each
    next one 0.70 m (within 0.10 m) from the last and driven the other way."""
    if not lines or len(lines) > 18:
        return False

    def unit(l):
        (ae, an), (be, bn) = l
        d = math.hypot(be - ae, bn - an)
        return ((be - ae) / d, (bn - an) / d)

    if any(abs(math.hypot(b[0] - a[0], b[1] - a[1]) - 30.0) > 1.0 for a, b in lines):
        return False
    for l0, l1 in zip(lines, lines[1:]):
        u, v = unit(l0), unit(l1)
        (s0e, s0n), (e0e, e0n) = l0
        de, dn = e0e - s0e, e0n - s0n
        apart = abs((dn * (l1[0][0] - s0e) - de * (l1[0][1] - s0n)) / math.hypot(de, dn))
        if not (u[0] * v[0] + u[1] * v[1] < -0.99 and abs(apart - 0.70) <= 0.10):
            return False
    return True


def line_stats(points, start, end):
    """The paper's Table 2 statistics of `points` (east, north) against the line start → end,
    with the definitions of `tramline sim` (README, "Definitions the paper leaves open"):
    |XTE| by Eq. 8; SD with n − 1; SE of the orthogonal least-squares line, n − 2; R² the
    squared Pearson correlation of easting and northing; p95 by linear interpolation."""
    de, dn = end[0] - start[0], end[1] - start[1]
    length = math.hypot(de, dn)
    rel = [(e - start[0], n - start[1]) for e, n in points]
    xte = [abs(dn * ve - de * vn) / length for ve, vn in rel]
    n = len(xte)
    mean = sum(xte) / n
    me, mn = sum(v[0] for v in rel) / n, sum(v[1] for v in rel) / n
    see = sum((v[0] - me) ** 2 for v in rel)
    snn = sum((v[1] - mn) ** 2 for v in rel)
    sen = sum((v[0] - me) * (v[1] - mn) for v in rel)
    phi = 0.5 * math.atan2(2 * sen, see - snn)
    perp = sum((-math.sin(phi) * (v[0] - me) + math.cos(phi) * (v[1] - mn)) ** 2 for v in rel)
    r2 = min(max(sen * sen / (see * snn), 0.0), 1.0) if see > 0 and snn > 0 else 0.0
    srt = sorted(xte)
    h = 0.95 * (n - 1)
    lo = min(int(math.floor(h)), n - 1)
    hi = min(lo + 1, n - 1)
    p95 = srt[lo] + (h - lo) * (srt[hi] - srt[lo])
    cm = 100.0
    return {
        "n": n,
        "max_xte_cm": max(xte) * cm,
        "min_xte_cm": min(xte) * cm,
        "mean_xte_cm": mean * cm,
        "sd_cm": math.sqrt(sum((x - mean) ** 2 for x in xte) / (n - 1)) * cm,
        "se_cm": math.sqrt(perp / (n - 2)) * cm,
        "r2": r2,
        "rms_cm": math.sqrt(sum(x * x for x in xte) / n) * cm,
        "p95_cm": p95 * cm,
    }


GUIDANCE = {"paper": 0, "pure-pursuit": 1, "stanley": 2, "tramline": 3}


def field_plan(tramline, out, lines=18, length=30.0, spacing=0.70, bearing=0.0, home="36.94,30.84"):
    """Writes the field as `tramline sim` drives it, the mission `tramline mission field`
    writes, to out/field.plan, and returns that path."""
    plan = Path(out) / "field.plan"
    subprocess.run([str(tramline), "mission", "field", "--lines", str(lines),
                    "--length", str(length), "--spacing", str(spacing),
                    "--bearing", str(bearing), "--home", home, "--out", str(plan)],
                   check=True, capture_output=True)
    return plan


def run_mission(plan, fmu_dir, fmi="2", pattern=None, speed=1.08, seed=1, guidance="paper",
                terrain=None, calibration="paper-offset", tramline=None, controller=None,
                unzip_dirs=None, on_line=None):
    """Drives the mission `plan` with a fresh controller and plant from `fmu_dir` and returns
    the report (the dict report.json holds); prints nothing.

    `pattern` is the field's {"lines", "length", "spacing", "bearing"} when `plan` is the field
    `field_plan` wrote, None for any other mission. `controller` sets more controller
    parameters by name (e.g. {"deadband_deg": 2.0}); `unzip_dirs` is a (controller, plant) pair
    of folders the FMUs are already extracted to; `on_line(record)` is called as each line
    closes. `tramline` is needed for calibration "five-coefficient" only.
    """
    terrain = terrain or ("paper" if pattern else "rough")
    lat0, lon0 = mission_home(plan)
    fmu_dir = Path(fmu_dir)
    suffix = "_fmi3" if fmi == "3" else ""
    ctrl_dir, plant_dir = unzip_dirs or (None, None)
    ctrl = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu", name="controller", unzip_dir=ctrl_dir)
    plant = Fmu(fmu_dir / f"tramline_plant{suffix}.fmu", name="plant", unzip_dir=plant_dir)
    try:
        return _drive(ctrl, plant, plan, fmu_dir, fmi, pattern, speed, seed, guidance, terrain,
                      calibration, tramline, controller or {}, (lat0, lon0), on_line)
    finally:
        ctrl.close()
        plant.close()


def _drive(ctrl, plant, plan, fmu_dir, fmi, pattern, speed, seed, guidance, terrain,
           calibration, tramline, controller, home, on_line):
    lat0, lon0 = home
    dt = 0.1  # the DefaultExperiment step: the paper's 10 Hz

    def terrain_of(line):
        if terrain == "paper":
            return 0 if line <= 9 else 1
        return 0 if terrain == "rough" else 1

    ctrl.set_string("mission_file", str(Path(plan).resolve()))
    ctrl.set("guidance", GUIDANCE[guidance])
    ctrl.set("cruise_speed_mps", speed)
    # The numbering of TL_CAL_MODE (core/src/tunables.rs): 0 none, 1 the paper's offset, 2 five coefficients.
    ctrl.set("calibration", {"none": 0, "paper-offset": 1, "five-coefficient": 2}[calibration])
    if calibration == "five-coefficient":
        if tramline is None:
            raise ValueError("the tramline program fits the five coefficients")
        # The 5-coefficient fit of the paper's Table 1 (`tramline calibrate core/data/paper_table1_calibration.csv`).
        fit = json.loads(subprocess.run(
            [str(tramline), "calibrate", str(ROOT / "core" / "data" / "paper_table1_calibration.csv"), "--json"],
            check=True, capture_output=True, text=True).stdout)["five_coefficient"]
        for k in "abcde":
            ctrl.set(f"compass_deviation_{k}_deg", fit[f"{k}_deg"])
    for name, value in controller.items():
        ctrl.set(name, value)
    # The plant starts at the mission's home: the field at 20° off its first line, as
    # `tramline sim` starts it; a mission facing 20°, the plant's own start.
    plant.set("origin_lat_deg", lat0)
    plant.set("origin_lon_deg", lon0)
    plant.set("initial_heading_deg", (pattern["bearing"] if pattern else 0.0) + 20.0)
    plant.set("seed", seed)
    plant.set("terrain", terrain_of(1))
    ctrl.init()
    plant.init()

    # The plant's frame and the controller's are both centred on home.
    pframe = Enu(lat0, lon0)
    wall = time.perf_counter()
    digest = hashlib.sha256()
    lines, driven, faults, open_line = [], [], 0, None
    tick = 0
    while True:
        t = tick * dt
        exchange(ctrl, plant)
        state = ctrl.get("state")
        faults += state == 5
        left, right = ctrl.get("left_wheel_speed_mps"), ctrl.get("right_wheel_speed_mps")
        digest.update(struct.pack("<dd", left, right))
        # The line bookkeeping of `tramline sim`: a line's points are its leg's ticks from the
        # in-place turn to the arrival; the arrival tick closes it.
        number, line = ctrl.get("leg_number"), ctrl.get("leg_line")
        if line > 0 and state not in (0, 4):
            if open_line is None or open_line["leg"] != number:
                leg = ((ctrl.get("leg_start_east_m"), ctrl.get("leg_start_north_m")),
                       (ctrl.get("leg_end_east_m"), ctrl.get("leg_end_north_m")))
                open_line = {"line": line, "leg": number, "start_s": t, "truth": [], "fixes": [],
                             "ends": leg}
                plant.set("terrain", terrain_of(line))
            open_line["truth"].append((plant.get("true_east_m"), plant.get("true_north_m")))
            if plant.get("gps_fix_quality") in (1, 2, 3, 4, 5, 8):
                open_line["fixes"].append(pframe.to_local(plant.get("gps_lat_deg"), plant.get("gps_lon_deg")))
        if state in (3, 4) and open_line is not None:
            o, open_line = open_line, None
            entry = line_stats(o["truth"], *o["ends"])
            rec = {"line": o["line"], **entry, "duration_s": t - o["start_s"],
                   "terrain": "rough" if terrain_of(o["line"]) == 0 else "smooth"}
            if len(o["fixes"]) >= 3:
                rec["gps"] = line_stats(o["fixes"], *o["ends"])
            lines.append(rec)
            driven.append(o["ends"])
            if on_line is not None:
                on_line(rec)
        if ctrl.get("mission_complete"):
            break
        if t >= 7200.0:
            break
        ctrl.step(t, dt)
        plant.step(t, dt)
        tick += 1
    wall = time.perf_counter() - wall
    complete = bool(ctrl.get("mission_complete"))
    east, north = plant.get("true_east_m"), plant.get("true_north_m")
    last_end = (ctrl.get("leg_end_east_m"), ctrl.get("leg_end_north_m"))
    mean = lambda xs: sum(xs) / len(xs) if xs else 0.0  # noqa: E731
    return {
        "config": {
            "fmu": {"fmi": fmi, "dir": str(fmu_dir), "wall_time_s": wall},
            "mission": str(plan),
            "pattern": None if not pattern else {
                "start": {"lat_deg": lat0, "lon_deg": lon0}, "bearing_deg": pattern["bearing"],
                "lines": pattern["lines"], "length_m": pattern["length"],
                "spacing_m": pattern["spacing"], "side": "right"},
            "seed": seed, "control_dt_s": dt, "terrain": terrain, "guidance": guidance,
            "autopilot": {v: ctrl.get(v) for v in ctrl.vars
                          if ctrl.vars[v].causality == "parameter" and v != "mission_file"},
            "sim": {v: plant.get(v) for v in plant.vars if plant.vars[v].causality == "parameter"},
        },
        "lines": lines,
        "summary": {
            "mean_of_means_cm": mean([l["mean_xte_cm"] for l in lines]),
            # XTE as the GPS saw it, like `tramline sim` (absent when no line had fixes).
            **({"gps_mean_of_means_cm": mean([l["gps"]["mean_xte_cm"] for l in lines if "gps" in l])}
               if any("gps" in l for l in lines) else {}),
            "mean_r2": mean([l["r2"] for l in lines]),
            "max_xte_cm": max((l["max_xte_cm"] for l in lines), default=0.0),
            "total_points": sum(l["n"] for l in lines),
            "duration_s": tick * dt,
            "completed": complete,
            "lines_completed": len(lines),
            "final_distance_to_target_m": math.hypot(east - last_end[0], north - last_end[1]),
            "fault_ticks": faults,
            **({"paper": {"mean_of_means_cm": 4.14, "mean_r2": 0.990}} if is_paper_field(driven) else {}),
            # SHA-256 of every step's left then right command, f64 little-endian (16 bytes a
            # step), from t = 0 to the step the mission completed: `tramline sim`'s digest.
            "command_digest": digest.hexdigest(),
        },
    }


def print_line(rec):
    print(f"line {rec['line']:2}: mean |XTE| {rec['mean_xte_cm']:5.2f} cm, max {rec['max_xte_cm']:5.2f} cm, "
          f"R² {rec['r2']:.3f}, {rec['n']} points", flush=True)


def default_tramline():
    """target/release/tramline, else target/debug/tramline, else None."""
    return next((p for p in (ROOT / "target" / "release" / "tramline", ROOT / "target" / "debug" / "tramline")
                 if p.exists()), None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "target" / "fmu")
    ap.add_argument("--fmi", choices=["2", "3"], default="2")
    ap.add_argument("--mission", type=Path, default=None,
                    help="a .plan or QGC WPL 110 mission instead of the paper's field (as tramline sim --mission)")
    ap.add_argument("--lines", type=int, default=18)
    ap.add_argument("--length", type=float, default=30.0)
    ap.add_argument("--spacing", type=float, default=0.70)
    ap.add_argument("--speed", type=float, default=1.08)
    ap.add_argument("--bearing", type=float, default=0.0)
    ap.add_argument("--home", default="36.94,30.84")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--guidance", choices=list(GUIDANCE), default="paper")
    ap.add_argument("--terrain", choices=["paper", "rough", "smooth"], default=None,
                    help="default: paper for the field, rough for a --mission")
    ap.add_argument("--calibration", choices=["paper-offset", "five-coefficient", "none"],
                    default="paper-offset")
    ap.add_argument("--tramline", type=Path, default=None,
                    help="the tramline program, which writes the field's plan (default: target/release or target/debug)")
    ap.add_argument("--out", type=Path, default=Path("out/fmu-field"))
    args = ap.parse_args()
    terrain = args.terrain or ("rough" if args.mission else "paper")
    if args.mission and terrain == "paper":
        sys.exit("--terrain paper is the paper's field's; a --mission is driven on one ground: rough or smooth")

    tramline = args.tramline or default_tramline()
    args.out.mkdir(parents=True, exist_ok=True)
    pattern = None
    if args.mission:
        plan = args.mission
    else:
        if tramline is None:
            sys.exit("the tramline program writes the field's plan: cargo build --release, or --tramline PATH")
        pattern = {"lines": args.lines, "length": args.length, "spacing": args.spacing,
                   "bearing": args.bearing}
        plan = field_plan(tramline, args.out, args.lines, args.length, args.spacing, args.bearing, args.home)
    if args.calibration == "five-coefficient" and tramline is None:
        sys.exit("the tramline program fits the five coefficients: cargo build --release, or --tramline PATH")

    report = run_mission(plan, args.fmu_dir, args.fmi, pattern, args.speed, args.seed, args.guidance,
                         terrain, args.calibration, tramline, on_line=print_line)
    (args.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    s, wall = report["summary"], report["config"]["fmu"]["wall_time_s"]
    print(f"{s['lines_completed']} lines in {s['duration_s']:.1f} s simulated ({wall:.1f} s wall): "
          f"mean of means {s['mean_of_means_cm']:.2f} cm, mean R² {s['mean_r2']:.3f}; "
          f"command digest {s['command_digest'][:16]}…; {args.out / 'report.json'}")


if __name__ == "__main__":
    main()
