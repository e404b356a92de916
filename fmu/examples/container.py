#!/usr/bin/env python3
"""Wire the FMI 3.0 controller and plant into one container FMU with fmpy.container_fmu, so
that a plain `fmpy simulate` runs a whole mission in closed loop:

    cargo run --release -p tramline-fmu
    cargo run --release -- mission field --lines 4 --out field.plan
    target/pyenv/bin/python fmu/examples/container.py --mission field.plan
    target/pyenv/bin/fmpy simulate target/fmu/tramline_closed_loop_fmi3.fmu --stop-time 200 \\
        --output-interval 0.1 --output-variables plant.true_east_m plant.true_north_m \\
        controller.mission_item controller.mission_complete

Each plant sensor output feeds the controller input of the same name and the controller's
wheel speeds feed the plant; the container applies the connections and then steps both, which
is `tramline sim`'s loop (tests/python/test_fmu_container.py checks the trajectory against
`tramline sim --mission`). With --mission the container's defaults are that mission (the
controller's `mission_file`, an absolute path) and its home as the plant's origin, so the
simulation needs no start values; without it the controller drives the one leg its `line_*`
parameters give. The seed, the law and the plant's start are parameters too; the true pose,
the GPS fix and the controller's state, item, wheel command and cross-track error are its
outputs.

The FMI 2.0 pair cannot be wired this way with fmpy 0.3.32: its container writer labels FMI 2
connections "Real", which the container binary does not accept.
"""

import argparse
import json
import math
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.container_fmu import Configuration
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Connection
from fmpy.model_description import (
    CoSimulation,
    DefaultExperiment,
    ModelDescription,
    ModelVariable,
    Unknown,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tramline_master import COMMANDS, SENSORS  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

PARAMETERS = {
    "controller": ["mission_file", "guidance", "line_start_lat_deg", "line_start_lon_deg",
                   "line_end_lat_deg", "line_end_lon_deg", "cruise_speed_mps", "calibration"],
    "plant": ["origin_lat_deg", "origin_lon_deg", "initial_heading_deg", "seed", "terrain"],
}
OUTPUTS = {
    "plant": ["true_east_m", "true_north_m", "true_heading_deg", "true_lat_deg", "true_lon_deg",
              "gps_lat_deg", "gps_lon_deg"],
    "controller": ["state", "arrived", "mission_item", "mission_complete",
                   "left_wheel_speed_mps", "right_wheel_speed_mps",
                   "xte_m", "distance_to_target_m", "est_heading_deg"],
}


def e7(deg):
    """Degrees as a mission item carries them: rounded to 1e-7 (half away from zero, as the
    core's `Item`), then back to degrees, the same f64 the mission runner reads."""
    return math.copysign(math.floor(abs(deg) * 1e7 + 0.5), deg) * 1e-7


def mission_home(path):
    """The home (item 0) of a .plan or QGC WPL 110 file, exactly as the controller reads it."""
    text = Path(path).read_text()
    if text.lstrip().startswith("{"):
        lat, lon = json.loads(text)["mission"]["plannedHomePosition"][:2]
    else:
        row = text.splitlines()[1].split()
        lat, lon = float(row[8]), float(row[9])
    return e7(lat), e7(lon)


def build(fmu_dir, out, mission=None):
    """Writes the container FMU of the FMI 3 pair in `fmu_dir` to `out`; with `mission` (a
    .plan or WPL file) its defaults drive that mission from its home."""
    starts = {}
    if mission is not None:
        lat, lon = mission_home(mission)
        # Start values travel as text (the shortest that reads back to the same f64).
        starts = {("controller", "mission_file"): str(Path(mission).resolve()),
                  ("plant", "origin_lat_deg"): repr(lat), ("plant", "origin_lon_deg"): repr(lon)}
    comps, vars_of = {}, {}
    for name in ("controller", "plant"):
        path = Path(fmu_dir) / f"tramline_{name}_fmi3.fmu"
        md = read_model_description(str(path))
        comps[name] = Component(name=name, filename=path, modelDescription=md)
        vars_of[name] = {v.name: v for v in md.modelVariables}
    c, p = comps["controller"], comps["plant"]
    connections = [Connection(startElement=p, startConnectors=[vars_of["plant"][n]],
                              endElement=c, endConnectors=[vars_of["controller"][n]]) for n in SENSORS]
    connections += [Connection(startElement=c, startConnectors=[vars_of["controller"][n]],
                               endElement=p, endConnectors=[vars_of["plant"][n]]) for n in COMMANDS]
    md = ModelDescription(
        fmiVersion="3.0",
        modelName="tramline_closed_loop",
        description="The Tramline controller driving the simulated robot along one leg (fmpy container)",
        instantiationToken="{7a3c5e1b-tramline-closed-loop-fmi3}",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=0.1),
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime="40.0", stepSize="0.1"),
    )
    md.modelVariables.append(ModelVariable(name="time", type="Float64", causality="independent",
                                           variability="continuous"))
    mappings, outputs = {}, []
    for comp_name, names in PARAMETERS.items():
        for n in names:
            src = vars_of[comp_name][n]
            mv = ModelVariable(name=f"{comp_name}.{n}", type=src.type, causality="parameter",
                               variability="fixed", initial="exact",
                               start=starts.get((comp_name, n), src.start),
                               description=src.description)
            md.modelVariables.append(mv)
            mappings[mv] = [(comps[comp_name], src)]
    for comp_name, names in OUTPUTS.items():
        for n in names:
            src = vars_of[comp_name][n]
            mv = ModelVariable(name=f"{comp_name}.{n}", type=src.type, causality="output",
                               variability=src.variability, initial="calculated",
                               description=src.description)
            md.modelVariables.append(mv)
            mappings[mv] = [(comps[comp_name], src)]
            outputs.append(mv)
    md.outputs = [Unknown(variable=v) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v) for v in outputs]
    config = Configuration(parallelDoStep=False, modelDescription=md, components=[c, p],
                           connections=connections, variableMappings=mappings)
    md.description = ("The Tramline controller driving the simulated robot through a mission "
                      "(mission_file) or along one leg (fmpy container)")
    work = Path(tempfile.mkdtemp())
    try:
        create_container_fmu(config, work, Path(out))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    fix_fmi3_string_starts(Path(out))
    return Path(out)


def fix_fmi3_string_starts(fmu):
    """fmpy 0.3.32 writes an FMI 3 String's start as a `start` attribute, which the FMI 3
    schema does not allow (fmpy's own validation refuses it): rewrite each as the `<Start
    value="..."/>` child element the standard defines, in place."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i.filename)) for i in z.infolist()]
    out = []
    for info, data in entries:
        if info.filename == "modelDescription.xml":
            text = data.decode("utf-8")
            text = re.sub(r'<String ([^>]*?) start="([^"]*)"([^>]*?)/>',
                          r'<String \1\3>\n      <Start value="\2"/>\n    </String>', text)
            data = text.encode("utf-8")
        out.append((info, data))
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w") as z:
        for info, data in out:
            z.writestr(info, data)
    tmp.replace(fmu)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "target" / "fmu")
    ap.add_argument("--mission", type=Path, default=None,
                    help="a .plan or QGC WPL 110 mission the container drives by default")
    ap.add_argument("--out", type=Path, default=None,
                    help="the container FMU [default: FMU_DIR/tramline_closed_loop_fmi3.fmu]")
    args = ap.parse_args()
    out = args.out or args.fmu_dir / "tramline_closed_loop_fmi3.fmu"
    print(build(args.fmu_dir, out, args.mission))


if __name__ == "__main__":
    main()
