#!/usr/bin/env python3
"""Drive the paper's 18-line field pattern with the Tramline FMUs coupled in fmpy, and write
the same report.json as `tramline sim` (config, lines[], summary).

    cargo run --release -p tramline-fmu              # writes target/fmu/*.fmu
    target/pyenv/bin/python fmu/examples/field.py    # or any Python with fmpy 0.3.32

The master gives the controller one leg at a time (line 1, the hop to line 2, line 2, …),
moves the plant onto smoother ground from line 10 as the paper's trial did, and records the
true and GPS positions of every tick. Each line's statistics (the paper's Table 2 columns)
are computed in the field's local plane with `tramline sim`'s definitions, so the report
can be compared with `tramline sim --json` number for number.

With --fmi 3 the FMI 3.0 FMUs are used (FMU3Slave).
"""

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tramline_master import Fmu, drive_leg, set_leg  # noqa: E402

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


def offset(p, azimuth_deg, d):
    a = math.radians(azimuth_deg)
    return (p[0] + d * math.sin(a), p[1] + d * math.cos(a))


def legs(args, frame):
    """Line 1, hop, line 2, …: (start, end) in the local frame and lat/lon, line number (0 = hop)."""
    ends = []
    for k in range(args.lines):
        a = offset((0.0, 0.0), args.bearing + 90.0, k * args.spacing)
        b = offset(a, args.bearing, args.length)
        ends.append((a, b) if k % 2 == 0 else (b, a))
    out = []
    for k, (s, e) in enumerate(ends):
        if k > 0:
            out.append((ends[k - 1][1], s, 0))
        out.append((s, e, k + 1))
    return [(s, e, frame.to_geodetic(*s), frame.to_geodetic(*e), n) for s, e, n in out]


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "target" / "fmu")
    ap.add_argument("--fmi", choices=["2", "3"], default="2")
    ap.add_argument("--lines", type=int, default=18)
    ap.add_argument("--length", type=float, default=30.0)
    ap.add_argument("--spacing", type=float, default=0.70)
    ap.add_argument("--speed", type=float, default=1.08)
    ap.add_argument("--bearing", type=float, default=0.0)
    ap.add_argument("--home", default="36.94,30.84")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--terrain", choices=["paper", "rough", "smooth"], default="paper")
    ap.add_argument("--calibration", choices=["paper-offset", "five-coefficient", "none"],
                    default="paper-offset")
    ap.add_argument("--tramline", type=Path, default=None,
                    help="the tramline program, for --calibration five-coefficient (default: target/release or target/debug)")
    ap.add_argument("--out", type=Path, default=Path("out/fmu-field"))
    args = ap.parse_args()

    tramline = args.tramline or next(
        (p for p in (ROOT / "target" / "release" / "tramline", ROOT / "target" / "debug" / "tramline")
         if p.exists()), None)
    if tramline is None and args.calibration == "five-coefficient":
        sys.exit("the tramline program fits the five coefficients: cargo build --release, or --tramline PATH")

    lat0, lon0 = (float(x) for x in args.home.split(","))
    frame = Enu(lat0, lon0)
    plan = legs(args, frame)
    suffix = "_fmi3" if args.fmi == "3" else ""
    ctrl = Fmu(args.fmu_dir / f"tramline_controller{suffix}.fmu", name="controller")
    plant = Fmu(args.fmu_dir / f"tramline_plant{suffix}.fmu", name="plant")
    dt = 0.1  # the DefaultExperiment step: the paper's 10 Hz

    def terrain_of(line):
        if args.terrain == "paper":
            return 0 if line <= 9 else 1
        return 0 if args.terrain == "rough" else 1

    _, _, start_ll, end_ll, _ = plan[0]
    set_leg(ctrl, start_ll, end_ll, 1)
    ctrl.set("cruise_speed_mps", args.speed)
    ctrl.set("calibration", {"paper-offset": 0, "five-coefficient": 1, "none": 2}[args.calibration])
    if args.calibration == "five-coefficient":
        # The 5-coefficient fit of the paper's Table 1 (`tramline calibrate core/data/paper_table1_calibration.csv`).
        fit = json.loads(subprocess.run(
            [str(tramline), "calibrate", str(ROOT / "core" / "data" / "paper_table1_calibration.csv"), "--json"],
            check=True, capture_output=True, text=True).stdout)["five_coefficient"]
        for k in "abcde":
            ctrl.set(f"compass_deviation_{k}_deg", fit[f"{k}_deg"])
    plant.set("origin_lat_deg", start_ll[0])
    plant.set("origin_lon_deg", start_ll[1])
    plant.set("initial_heading_deg", (args.bearing + 20.0) % 360.0)
    plant.set("seed", args.seed)
    plant.set("terrain", terrain_of(1))
    ctrl.init()
    plant.init()

    # The plant's frame is centred on the first line's start, as the controller's.
    pframe = Enu(*start_ll)
    wall = time.perf_counter()
    tick, faults, lines = 0, 0, []
    for s, e, s_ll, e_ll, number in plan:
        if number:
            plant.set("terrain", terrain_of(number))
        set_leg(ctrl, s_ll, e_ll, number)
        truth, fixes, started = [], [], [None]

        def on_tick(k, t):
            nonlocal faults
            state = ctrl.get("state")
            faults += state == 5
            if state in (1, 2, 3):
                if started[0] is None:
                    started[0] = t
                truth.append((plant.get("true_east_m"), plant.get("true_north_m")))
                if plant.get("gps_fix_quality") in (1, 2, 3, 4, 5, 8):
                    fixes.append(pframe.to_local(plant.get("gps_lat_deg"), plant.get("gps_lon_deg")))
            if state == 3:
                started.append(t)  # the arrival tick closes the line

        tick = drive_leg(ctrl, plant, tick, dt, 20000, on_tick)
        if not number:
            continue
        # The leg in the plant's frame (centred on the first line's start).
        ls, le_ = pframe.to_local(*s_ll), pframe.to_local(*e_ll)
        entry = line_stats(truth, ls, le_)
        line = {"line": number, **entry, "duration_s": started[-1] - started[0],
                "terrain": "rough" if terrain_of(number) == 0 else "smooth"}
        if len(fixes) >= 3:
            line["gps"] = line_stats(fixes, ls, le_)
        lines.append(line)
        print(f"line {number:2}: mean |XTE| {entry['mean_xte_cm']:5.2f} cm, max {entry['max_xte_cm']:5.2f} cm, "
              f"R² {entry['r2']:.3f}, {entry['n']} points", flush=True)
    wall = time.perf_counter() - wall
    east, north = plant.get("true_east_m"), plant.get("true_north_m")
    last_end = plan[-1][1]
    le = pframe.to_local(*frame.to_geodetic(*last_end))
    mean = lambda xs: sum(xs) / len(xs) if xs else 0.0  # noqa: E731
    report = {
        "config": {
            "fmu": {"fmi": args.fmi, "dir": str(args.fmu_dir), "wall_time_s": wall},
            "pattern": {"start": {"lat_deg": lat0, "lon_deg": lon0}, "bearing_deg": args.bearing,
                        "lines": args.lines, "length_m": args.length, "spacing_m": args.spacing,
                        "side": "right"},
            "seed": args.seed, "control_dt_s": dt, "terrain": args.terrain,
            "start_heading_offset_deg": 20.0,
            "autopilot": {v: ctrl.get(v) for v in ctrl.vars if ctrl.vars[v].causality == "parameter"},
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
            "completed": len(lines) == args.lines,
            "lines_completed": len(lines),
            "final_distance_to_target_m": math.hypot(east - le[0], north - le[1]),
            "fault_ticks": faults,
            "paper": {"mean_of_means_cm": 4.14, "mean_r2": 0.990},
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    s = report["summary"]
    print(f"{s['lines_completed']} lines in {s['duration_s']:.1f} s simulated ({wall:.1f} s wall): "
          f"mean of means {s['mean_of_means_cm']:.2f} cm (paper 4.14), mean R² {s['mean_r2']:.3f} (paper 0.990); "
          f"{args.out / 'report.json'}")
    ctrl.close()
    plant.close()


if __name__ == "__main__":
    main()
