#!/usr/bin/env python3
"""A parameter study of whole missions through the Tramline FMU pair, run in parallel on Dask:
every point of a grid of the paper's law's deadband and the cruise speed, for every seed, drives
the whole field (or --mission FILE) as fmu/examples/field.py does, and one table collects the
results.

    cargo run --release -p tramline-fmu && cargo build --release
    target/pyenv/bin/python fmu/examples/sweep.py --deadband 1,2,3 --speed 0.8,1.08,1.5 --seeds 1-4
    target/pyenv/bin/python fmu/examples/sweep.py --lines 4 --length 10 --seeds 1-8 --serial
    target/pyenv/bin/python fmu/examples/sweep.py --mission my.plan --scheduler tcp://10.0.0.5:8786

Each run is one grid point and one seed: a worker loads its own controller and plant (fmpy FMUs
cannot be pickled), drives the mission with field.py's `run_mission` and returns a plain dict.
The runs go to a LocalCluster on 127.0.0.1 (one single-threaded worker process per core by
default), to an existing cluster with --scheduler, or with --serial one after the other in this
process, with no Dask at all; the rows are the same either way, bit for bit.

Writes DIR/sweep.csv (one row per run), DIR/sweep.parquet when pyarrow is installed, and
DIR/sweep.png (the mean of the lines' mean |XTE| against one swept parameter, a line for each
value of the other, the seeds averaged, their standard deviation as error bars), and prints the
runs per minute and per core.
"""

import argparse
import csv
import math
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

EXAMPLES = str(Path(__file__).resolve().parent)
sys.path.insert(0, EXAMPLES)

from field import GUIDANCE, default_tramline, field_plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

# The table's columns, in order: the run's parameters, then its results.
COLUMNS = ["run", "guidance", "fmi", "deadband_deg", "cruise_speed_mps", "seed",
           "mean_of_means_cm", "max_xte_cm", "duration_s", "lines_completed", "completed",
           "command_digest", "wall_s"]
SWEPT = {"deadband": "deadband_deg", "speed": "cruise_speed_mps"}


def number_list(positive=False):
    """An argparse type: "1,2.5,3" or "START:STOP:STEP" (STOP included), or both, comma-separated."""
    def parse(text):
        values = []
        for part in text.split(","):
            fields = part.split(":")
            try:
                nums = [float(f) for f in fields]
            except ValueError:
                bad = next(f for f in fields if not _is_number(f))
                raise argparse.ArgumentTypeError(f"{bad.strip()!r} is not a number")
            if len(nums) == 1:
                values.append(nums[0])
            elif len(nums) == 3 and nums[2] > 0 and nums[1] >= nums[0]:
                count = int(math.floor((nums[1] - nums[0]) / nums[2] + 1e-9)) + 1
                values.extend(round(nums[0] + i * nums[2], 12) for i in range(count))
            else:
                raise argparse.ArgumentTypeError(
                    f"{part!r} is not a range START:STOP:STEP with STOP >= START and STEP > 0")
        for v in values:
            if not math.isfinite(v) or v < 0 or (positive and v == 0):
                raise argparse.ArgumentTypeError(
                    f"{v:g} is out of range (must be {'above' if positive else 'at least'} 0)")
        return list(dict.fromkeys(values))
    return parse


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def seed_list(text):
    """An argparse type: seeds as "1-4", "1,3,7" or both ("1-4,9")."""
    seeds = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not (lo.isdigit() and (not sep or hi.isdigit())):
            raise argparse.ArgumentTypeError(f"{part.strip()!r} is not a seed (0, 1, ...) nor a range A-B")
        a, b = int(lo), int(hi) if sep else int(lo)
        if b < a:
            raise argparse.ArgumentTypeError(f"{part.strip()!r} is an empty range")
        seeds.extend(range(a, b + 1))
    if max(seeds) > 2**32 - 1:
        raise argparse.ArgumentTypeError("seeds go up to 4294967295")
    return list(dict.fromkeys(seeds))


def home_arg(text):
    """An argparse type: "LAT,LON" in degrees, kept as the text `tramline mission field` takes."""
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not LAT,LON in degrees")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r} is off the globe")
    return text


def positive(kind=float):
    """An argparse type: a number above 0."""
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'a whole number' if kind is int else 'a number'}")
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{text!r} must be above 0")
        return v
    return parse


class Parser(argparse.ArgumentParser):
    """argparse, with its errors as "--flag: what is wrong" (exit status 2)."""

    def error(self, message):
        super().error(re.sub(r"^argument ([-\w/]+): ", r"\1: ", message))


def parse_args(argv=None):
    ap = Parser(
        description=__doc__.split("\n\n")[0],
        epilog="Lists are comma-separated: numbers (--deadband, --speed) also take START:STOP:STEP, "
               "seeds take A-B. Outputs: DIR/sweep.csv, DIR/sweep.png, and DIR/sweep.parquet when "
               "pyarrow is installed (it is optional: pip install pyarrow). Workers of a --scheduler "
               "cluster must have fmpy and see this repository, the FMUs and DIR at the same paths.")
    grid = ap.add_argument_group("the grid")
    grid.add_argument("--deadband", type=number_list(), default=[3.0], metavar="LIST",
                      help="the paper's law's deadband_deg, e.g. 1,2,3 or 1:3:0.5 (default 3; "
                           "only --guidance paper has one)")
    grid.add_argument("--speed", type=number_list(positive=True), default=[1.08], metavar="LIST",
                      help="cruise_speed_mps, e.g. 0.8,1.08,1.5 (default 1.08)")
    grid.add_argument("--seeds", type=seed_list, default=[1], metavar="LIST",
                      help="the plant's seeds, e.g. 1-4 or 1,5,9 (default 1)")
    grid.add_argument("--guidance", choices=list(GUIDANCE), default="paper")
    field = ap.add_argument_group("the mission", "the paper's serpentine field as `tramline mission field` "
                                                 "writes it, or --mission FILE")
    field.add_argument("--mission", type=Path, default=None, metavar="FILE",
                       help="a .plan or QGC WPL 110 mission instead of the field")
    field.add_argument("--lines", type=positive(int), default=18, metavar="N", help="default 18")
    field.add_argument("--length", type=positive(), default=30.0, metavar="M", help="metres (default 30)")
    field.add_argument("--spacing", type=positive(), default=0.70, metavar="M", help="metres (default 0.70)")
    field.add_argument("--bearing", type=float, default=0.0, metavar="DEG",
                       help="degrees of the first line (default 0)")
    field.add_argument("--home", type=home_arg, default="36.94,30.84", metavar="LAT,LON", help="default 36.94,30.84")
    run = ap.add_argument_group("where it runs")
    run.add_argument("--fmi", choices=["2", "3"], default="2", help="FMI 2.0 or 3.0 FMUs (default 2)")
    run.add_argument("--fmu-dir", type=Path, default=ROOT / "target" / "fmu", metavar="DIR",
                     help="the folder with the four .fmu files (default: target/fmu)")
    run.add_argument("--tramline", type=Path, default=None, metavar="PATH",
                     help="the tramline program, which writes the field's plan "
                          "(default: target/release or target/debug)")
    run.add_argument("--workers", type=positive(int), default=None, metavar="N",
                     help=f"LocalCluster worker processes, one thread each (default: the CPU count, {os.cpu_count()})")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="the scheduler of an existing Dask cluster (e.g. tcp://127.0.0.1:8786) "
                          "instead of a LocalCluster")
    run.add_argument("--serial", action="store_true", help="no Dask: the same runs in this process, in order")
    ap.add_argument("--plot-x", choices=list(SWEPT), default=None,
                    help="the parameter on the plot's x axis (default: the one with more values, deadband on a tie)")
    ap.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR",
                    help="where the table, the plot and the field's plan go (default: out/sweep)")
    args = ap.parse_args(argv)
    check_args(ap, args)
    return args


def check_args(ap, args):
    """The checks argparse's types cannot make alone; each names its flag (exit status 2)."""
    if args.serial and (args.scheduler or args.workers):
        ap.error(f"{'--scheduler' if args.scheduler else '--workers'}: not with --serial")
    if args.scheduler and args.workers:
        ap.error("--workers: not with --scheduler (the cluster has its own)")
    suffix = "_fmi3" if args.fmi == "3" else ""
    for name in ("controller", "plant"):
        if not (args.fmu_dir / f"tramline_{name}{suffix}.fmu").is_file():
            ap.error(f"--fmu-dir: no tramline_{name}{suffix}.fmu in {args.fmu_dir} "
                     "(cargo run --release -p tramline-fmu writes them to target/fmu)")
    if args.mission is not None and not args.mission.is_file():
        ap.error(f"--mission: no such file: {args.mission}")
    if args.mission is None:
        args.tramline = args.tramline or default_tramline()
        if args.tramline is None or not Path(args.tramline).is_file():
            ap.error(f"--tramline: {args.tramline or 'target/release/tramline'} not found "
                     "(it writes the field's plan: cargo build --release, or --tramline PATH)")
    if not args.serial and not args.scheduler:
        args.workers = args.workers or os.cpu_count() or 1
    if args.guidance != "paper" and args.deadband != [3.0]:
        # deadband_deg applies to the paper's law only (TL_DEADBAND, core/src/tunables.rs): the
        # controller FMU refuses it under a line law rather than ignore it.
        ap.error(f"--deadband: only --guidance paper has a deadband (deadband_deg applies to the "
                 f"paper's law only), not --guidance {args.guidance}")


def run_specs(args, plan, unzip_dirs):
    """The runs, plain dicts in grid order (deadband, then speed, then seed)."""
    pattern = None if args.mission else {"lines": args.lines, "length": args.length,
                                         "spacing": args.spacing, "bearing": args.bearing}
    specs = []
    for deadband in args.deadband:
        for speed in args.speed:
            for seed in args.seeds:
                specs.append({"run": len(specs), "plan": str(Path(plan).resolve()),
                              "fmu_dir": str(args.fmu_dir.resolve()), "fmi": args.fmi,
                              "unzip_dirs": unzip_dirs, "pattern": pattern,
                              "guidance": args.guidance, "deadband_deg": deadband,
                              "cruise_speed_mps": speed, "seed": seed})
    return specs


def run_one(spec):
    """One run, in whichever process runs it: loads a fresh FMU pair, drives the whole mission,
    returns the table's row (a plain dict)."""
    if EXAMPLES not in sys.path:
        sys.path.insert(0, EXAMPLES)
    from field import run_mission

    wall = time.perf_counter()
    report = run_mission(spec["plan"], spec["fmu_dir"], spec["fmi"], spec["pattern"],
                         speed=spec["cruise_speed_mps"], seed=spec["seed"], guidance=spec["guidance"],
                         controller=({"deadband_deg": spec["deadband_deg"]}
                                     if spec["guidance"] == "paper" else {}),
                         unzip_dirs=spec["unzip_dirs"])
    s = report["summary"]
    row = {k: spec[k] for k in COLUMNS if k in spec}
    row.update({k: s[k] for k in ("mean_of_means_cm", "max_xte_cm", "duration_s", "lines_completed",
                                  "completed", "command_digest")})
    row["wall_s"] = time.perf_counter() - wall
    return row


def extract_pair(fmu_dir, fmi, into):
    """Unzips the controller and the plant once for all runs (each run still instantiates its
    own); returns the (controller, plant) folders."""
    from fmpy import extract

    suffix = "_fmi3" if fmi == "3" else ""
    return [extract(str(Path(fmu_dir) / f"tramline_{n}{suffix}.fmu"), unzipdir=str(Path(into) / n))
            for n in ("controller", "plant")]


class Progress:
    """A tqdm bar on a terminal; elsewhere (or without tqdm) one line per finished run."""

    def __init__(self, total):
        self.total, self.done, self.bar = total, 0, None
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, unit="run", dynamic_ncols=True)
            except ImportError:
                pass

    def update(self, row):
        self.done += 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"last {row['mean_of_means_cm']:.2f} cm", refresh=False)
            self.bar.update(1)
        else:
            print(f"run {self.done}/{self.total}: deadband {row['deadband_deg']:g}°, speed "
                  f"{row['cruise_speed_mps']:g} m/s, seed {row['seed']}: mean of means "
                  f"{row['mean_of_means_cm']:.2f} cm, {row['wall_s']:.1f} s", flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def failed(spec, e):
    return RuntimeError(f"run {spec['run']} (deadband {spec['deadband_deg']:g}, speed "
                        f"{spec['cruise_speed_mps']:g}, seed {spec['seed']}) failed: {e}")


def run_serial(specs, progress):
    rows = []
    for spec in specs:
        try:
            rows.append(run_one(spec))
        except Exception as e:
            raise failed(spec, e) from e
        progress.update(rows[-1])
    return rows


def run_dask(specs, progress, client):
    """Submits every run and collects the rows as they finish; on a failed run, cancels the rest."""
    from distributed import as_completed

    futures = [client.submit(run_one, spec, pure=False) for spec in specs]
    spec_of = {f.key: spec for f, spec in zip(futures, specs)}
    rows = []
    for future in as_completed(futures):
        try:
            rows.append(future.result())
        except Exception as e:
            client.cancel(futures)
            raise failed(spec_of[future.key], e) from e
        progress.update(rows[-1])
    return sorted(rows, key=lambda r: r["run"])


def timed(run, specs, *extra):
    """`run(specs, progress, *extra)` under a progress bar; returns (rows, seconds it took)."""
    progress = Progress(len(specs))
    t0 = time.perf_counter()
    try:
        rows = run(specs, progress, *extra)
    finally:
        progress.close()
    return rows, time.perf_counter() - t0


def sweep(args, specs):
    """Runs `specs` where args says; returns (rows, cores, seconds the runs took)."""
    if args.serial:
        rows, seconds = timed(run_serial, specs)
        return rows, 1, seconds
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = None
    if not args.scheduler:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0")
    try:
        with Client(cluster or args.scheduler) as client:
            workers = len(client.nthreads())
            cores = sum(client.nthreads().values())
            print(f"{'cluster' if args.scheduler else 'LocalCluster'} {client.scheduler.address}: "
                  f"{workers} worker{'s' * (workers != 1)}, {cores} thread{'s' * (cores != 1)}, "
                  f"up in {time.perf_counter() - t0:.1f} s", flush=True)
            rows, seconds = timed(run_dask, specs, client)
    finally:
        if cluster is not None:
            cluster.close()
    return rows, cores, seconds


def write_table(rows, out):
    """DIR/sweep.csv, and DIR/sweep.parquet when pyarrow is there; returns the paths written."""
    paths = [out / "sweep.csv"]
    with open(paths[0], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        # repr() of a float reads back as the same float: the table keeps every bit.
        w.writerows({k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    paths.append(out / "sweep.parquet")
    pq.write_table(pa.Table.from_pylist(rows), paths[1])
    return paths


def seed_stats(rows, x_key, line_key):
    """{line value: [(x, mean, sd over the seeds), ...]} of mean_of_means_cm."""
    groups = {}
    for r in rows:
        groups.setdefault(r[line_key], {}).setdefault(r[x_key], []).append(r["mean_of_means_cm"])
    stats = {}
    for line, by_x in groups.items():
        stats[line] = []
        for x, vs in sorted(by_x.items()):
            m = sum(vs) / len(vs)
            sd = math.sqrt(sum((v - m) ** 2 for v in vs) / (len(vs) - 1)) if len(vs) > 1 else 0.0
            stats[line].append((x, m, sd))
    return stats


def plot(rows, args, path):
    """DIR/sweep.png: mean of means against one swept parameter, a line per value of the other."""
    try:
        import matplotlib
    except ImportError:
        print("no sweep.png: matplotlib is not installed", file=sys.stderr)
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_name = args.plot_x or ("speed" if len(args.speed) > len(args.deadband) else "deadband")
    line_name = "speed" if x_name == "deadband" else "deadband"
    units = {"deadband": "°", "speed": " m/s"}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for line, pts in sorted(seed_stats(rows, SWEPT[x_name], SWEPT[line_name]).items()):
        xs, ms, sds = zip(*pts)
        ax.errorbar(xs, ms, yerr=sds, marker="o", capsize=4, label=f"{line_name} {line:g}{units[line_name]}")
    where = args.mission.name if args.mission else f"{args.lines} × {args.length:g} m field"
    ax.set_title(f"{where}, {args.guidance} guidance, FMI {args.fmi}: "
                 f"{len(args.seeds)} seed{'s' if len(args.seeds) > 1 else ''} a point (± SD)")
    ax.set_xlabel({"deadband": "deadband_deg (°)", "speed": "cruise_speed_mps (m/s)"}[x_name])
    ax.set_ylabel("mean of the lines' mean |XTE| (cm)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def main(argv=None):
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    plan = args.mission or field_plan(args.tramline, args.out, args.lines, args.length, args.spacing,
                                      args.bearing, args.home)
    # The unzipped FMUs live in DIR (every worker must see them), only as long as the sweep.
    work = Path(tempfile.mkdtemp(prefix=".fmu-", dir=args.out))
    try:
        specs = run_specs(args, plan, extract_pair(args.fmu_dir, args.fmi, work))
        try:
            rows, cores, seconds = sweep(args, specs)
        except RuntimeError as e:
            sys.exit(str(e))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    paths = write_table(rows, args.out)
    png = plot(rows, args, args.out / "sweep.png")
    per_min = len(rows) / seconds * 60
    done = sum(r["completed"] for r in rows)
    print(f"{len(rows)} runs ({done} completed) in {seconds:.1f} s on {cores} core{'s' if cores > 1 else ''}: "
          f"{per_min:.1f} runs/min, {per_min / cores:.1f} runs/min per core")
    print("wrote " + ", ".join(str(p) for p in paths + ([png] if png else [])))


if __name__ == "__main__":
    main()
