"""Wrong use of the FMUs from fmpy: each call gives the standard's status (Error, or NULL
from instantiate) and a message through the host's logger, and the Python process lives on."""

import math
import sys
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "fmu" / "examples"))

from tramline_master import Fmu  # noqa: E402

ERROR = 3
VERSIONS = pytest.mark.parametrize("suffix", ["", "_fmi3"], ids=["fmi2", "fmi3"])


def errors(f):
    return [m for s, m in f.messages if s == ERROR]


@VERSIONS
def test_do_step_before_initialisation(fmu_dir, suffix):
    f = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu")
    with pytest.raises(FMICallException) as e:
        f.step(0.0, 0.1)
    assert e.value.status == ERROR
    assert any("DoStep: doStep is not allowed in state instantiated" in m for m in errors(f)), f.messages
    # The instance is in the error state; a reset brings it back and it runs.
    f.fmu.reset()
    f.init()
    f.step(0.0, 0.1)
    assert f.get("time") == pytest.approx(0.1)
    f.close()


@VERSIONS
def test_a_wrong_guid_is_refused(fmu_dir, suffix):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Fmu(fmu_dir / f"tramline_plant{suffix}.fmu", guid="{00000000-1111-2222-3333-444444444444}")
    # The message went to the logger: instantiate again with a logger we can read.
    captured = []
    import tramline_master

    class Capturing(tramline_master.Fmu):
        def _log2(self, *a):
            captured.append(a[-1].decode())

        def _log3(self, *a):
            captured.append(a[-1].decode())

    with pytest.raises(Exception):
        Capturing(fmu_dir / f"tramline_plant{suffix}.fmu", guid="{wrong}")
    assert any("{wrong} is not this FMU's" in m for m in captured), captured


@VERSIONS
def test_nan_on_an_input_is_refused_with_its_name(fmu_dir, suffix):
    f = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu")
    f.init()
    with pytest.raises(FMICallException) as e:
        f.set("compass_heading_deg", math.nan)
    assert e.value.status == ERROR
    assert any("compass_heading_deg must be a finite number, got NaN" in m for m in errors(f)), f.messages
    # The value was not taken.
    assert f.get("compass_heading_deg") == 0.0
    f.fmu.freeInstance()


@VERSIONS
def test_a_fixed_parameter_cannot_be_set_after_initialisation(fmu_dir, suffix):
    f = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu")
    f.set("deadband_deg", 2.0)  # before: fine
    f.init()
    assert f.get("deadband_deg") == 2.0
    with pytest.raises(FMICallException) as e:
        f.set("deadband_deg", 5.0)
    assert e.value.status == ERROR
    assert any("deadband_deg is a fixed parameter: it cannot be set after initialisation" in m
               for m in errors(f)), f.messages
    assert f.get("deadband_deg") == 2.0
    f.fmu.freeInstance()
    # The plant's terrain is tunable: allowed between steps.
    p = Fmu(fmu_dir / f"tramline_plant{suffix}.fmu")
    p.init()
    p.set("terrain", 1)
    p.step(0.0, 0.1)
    assert p.get("terrain") == 1 and not errors(p)
    p.close()


@VERSIONS
def test_terminate_twice(fmu_dir, suffix):
    f = Fmu(fmu_dir / f"tramline_plant{suffix}.fmu")
    f.init()
    f.step(0.0, 0.1)
    f.fmu.terminate()
    with pytest.raises(FMICallException) as e:
        f.fmu.terminate()
    assert e.value.status == ERROR
    assert any("terminate is not allowed in state terminated" in m for m in errors(f)), f.messages
    # Getters still work after terminate.
    assert f.get("time") == pytest.approx(0.1)
    f.fmu.freeInstance()


@VERSIONS
def test_other_wrong_calls(fmu_dir, suffix):
    f = Fmu(fmu_dir / f"tramline_controller{suffix}.fmu")
    # An unknown GGA code, an unknown calibration: refused with the range.
    with pytest.raises(FMICallException):
        f.set("gps_fix_quality", 9)
    assert any("gps_fix_quality must be within 0..8, got 9" in m for m in errors(f))
    f.fmu.reset()
    with pytest.raises(FMICallException):
        f.set("calibration", 7)
    assert any("calibration must be within 0..2, got 7" in m for m in errors(f))
    f.fmu.reset()
    # A zero-length leg: refused when the model is built, naming the leg.
    f.set("line_end_lat_deg", 36.94)  # = line_start_lat_deg: the leg has no length
    with pytest.raises(FMICallException):
        f.init()
    assert any("the leg (line_start_*, line_end_*)" in m for m in errors(f)), f.messages
    f.fmu.reset()
    # A step from another time than the FMU's.
    f.init()
    with pytest.raises(FMICallException):
        f.step(5.0, 0.1)
    assert any("currentCommunicationPoint 5 is not the FMU's time 0" in m for m in errors(f)), f.messages
    f.fmu.freeInstance()
