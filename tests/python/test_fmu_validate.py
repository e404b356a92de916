"""The four FMUs as an importer sees them: fmpy's validation finds no problem, simulate_fmu
runs each with the numbers its defaults imply, and the shared library exports every function
fmpy's FMU2Slave / FMU3Slave resolve."""

import ctypes
import inspect
import subprocess
import zipfile

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

FMUS = {
    "tramline_controller.fmu": ("2.0", "binaries/linux64/tramline_controller.so"),
    "tramline_plant.fmu": ("2.0", "binaries/linux64/tramline_plant.so"),
    "tramline_controller_fmi3.fmu": ("3.0", "binaries/x86_64-linux/tramline_controller.so"),
    "tramline_plant_fmi3.fmu": ("3.0", "binaries/x86_64-linux/tramline_plant.so"),
}


@pytest.mark.parametrize("name", sorted(FMUS))
def test_fmpy_validate_finds_no_problem(fmu_dir, name):
    path = fmu_dir / name
    problems = validate_fmu(str(path))
    print(name, "validate_fmu:", problems)
    assert problems == []
    md = fmpy.read_model_description(str(path))
    version, binary = FMUS[name]
    assert md.fmiVersion == version
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.defaultExperiment.stepSize == "0.1" or float(md.defaultExperiment.stepSize) == 0.1
    assert binary in zipfile.ZipFile(path).namelist()


@pytest.mark.parametrize("suffix", ["", "_fmi3"])
def test_simulate_fmu_runs_the_controller_alone(fmu_dir, suffix):
    # With its default inputs (a fix at the line's start, the compass reading 0°, i.e.
    # 350.79° true after the paper's 9.21° offset, and the line running north) the robot
    # must first turn in place to the right: left forward, right backward, state 1 (rotate).
    r = fmpy.simulate_fmu(str(fmu_dir / f"tramline_controller{suffix}.fmu"), stop_time=3.0)
    last = r[-1]
    assert len(r) == 31 and abs(last["time"] - 3.0) < 1e-9
    assert last["state"] == 1
    assert last["left_wheel_speed_mps"] > 0.05 and last["right_wheel_speed_mps"] == -last["left_wheel_speed_mps"]
    assert last["left_motor_cmd"] == -last["right_motor_cmd"] > 0
    assert abs(last["est_heading_deg"] - 350.79) < 2.0
    assert abs(last["distance_to_target_m"] - 30.0) < 0.1


@pytest.mark.parametrize("suffix", ["", "_fmi3"])
def test_simulate_fmu_runs_the_plant_alone(fmu_dir, suffix):
    # Wheels stopped: the robot stays at its start facing 20°; the RTK fix scatters by
    # centimetres around it; the compass reads the heading plus its deviation.
    r = fmpy.simulate_fmu(str(fmu_dir / f"tramline_plant{suffix}.fmu"), stop_time=5.0)
    assert len(r) == 51
    assert all(row["true_east_m"] == 0.0 and row["true_north_m"] == 0.0 for row in r)
    assert all(row["true_heading_deg"] == 20.0 for row in r)
    assert all(row["gps_fix_quality"] == 4 for row in r)
    lat_m = [(row["gps_lat_deg"] - 36.94) * 111_000 for row in r]
    assert max(abs(x) for x in lat_m) < 0.15 and len(set(lat_m)) > 40
    assert all(0 < row["gps_reported_sigma_m"] < 0.1 for row in r)
    assert all(15.0 < row["compass_heading_deg"] < 40.0 and row["compass_valid"] for row in r)


def exported(so):
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True)
    if out.returncode == 0:
        return {line.split()[-1] for line in out.stdout.splitlines() if " T " in line}
    return None


@pytest.mark.parametrize("name", sorted(FMUS))
def test_every_function_fmpy_resolves_is_exported(fmu_dir, name, tmp_path):
    version, binary = FMUS[name]
    zipfile.ZipFile(fmu_dir / name).extract(binary, tmp_path)
    so = tmp_path / binary
    cls, prefix = (FMU2Slave, "fmi2") if version == "2.0" else (FMU3Slave, "fmi3")
    wanted = [n for n, _ in inspect.getmembers(cls) if n.startswith(prefix)]
    assert len(wanted) == (34 if prefix == "fmi2" else 75)
    lib = ctypes.CDLL(str(so))
    missing = [n for n in wanted if not hasattr(lib, n)]
    assert missing == []
    symbols = exported(so)
    if symbols is not None:  # nm is there: the same list from the dynamic symbol table
        assert set(wanted) <= symbols
        # Both versions' functions are in the one library (one .so serves all four FMUs).
        assert len([s for s in symbols if s.startswith("fmi2")]) == 34
        assert len([s for s in symbols if s.startswith("fmi3")]) == 75
    version_fn = getattr(lib, f"{prefix}GetVersion")
    version_fn.restype = ctypes.c_char_p
    assert version_fn() == version.encode()
    if prefix == "fmi2":
        lib.fmi2GetTypesPlatform.restype = ctypes.c_char_p
        assert lib.fmi2GetTypesPlatform() == b"default"
