"""A small fmpy master for the Tramline FMUs: load an FMU (FMI 2 or 3) and address its
variables by name, and couple the controller with the plant.

The coupling is `tramline sim`'s reference loop: at each communication point t the plant's
sensor outputs go to the controller's inputs of the same name, the controller's wheel speeds
(its outputs at t, computed from its inputs at t) go to the plant, then both step to t + h.
The tests in tests/python use this module, and fmu/examples/field.py drives the paper's field
with it (the controller in `mission_file` mode: `drive_mission`).
"""

import shutil
import weakref
from ctypes import byref

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy

# Plant outputs that feed the controller's inputs of the same name.
SENSORS = [
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_heading_deg",
    "compass_valid",
    "compass_warning",
]
# Controller outputs that feed the plant's inputs of the same name.
COMMANDS = ["left_wheel_speed_mps", "right_wheel_speed_mps"]


class Fmu:
    """One instance of a Tramline FMU, FMI 2 or FMI 3, with get/set by variable name.

    Messages from the FMU's logger are kept in `messages` as (status, text) pairs.
    `guid` overrides the GUID / instantiation token (to test a wrong one). Without `unzip_dir`
    the FMU is extracted to a temporary folder of its own, removed by `close()` (or, if close is
    never reached, when the instance is collected or the interpreter exits): an FMU unzips to
    about 28 MB, and a run of the test suites opens hundreds.
    """

    def __init__(self, path, name=None, guid=None, unzip_dir=None, logging_on=False):
        md = read_model_description(str(path))
        self.fmi3 = md.fmiVersion.startswith("3")
        if unzip_dir is None:
            self.unzip_dir = extract(str(path))
            self._remove_unzipped = weakref.finalize(self, shutil.rmtree, self.unzip_dir, True)
        else:
            self.unzip_dir = unzip_dir
            self._remove_unzipped = None
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages = []
        ident = md.coSimulation.modelIdentifier
        name = name or ident
        token = md.guid if guid is None else guid
        if self.fmi3:
            self.fmu = FMU3Slave(
                guid=token,
                unzipDirectory=self.unzip_dir,
                modelIdentifier=ident,
                instanceName=name,
            )
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)
        else:
            self.fmu = FMU2Slave(
                guid=token,
                unzipDirectory=self.unzip_dir,
                modelIdentifier=ident,
                instanceName=name,
            )
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(cb))
            self._callbacks = cb  # kept alive as long as the instance
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)

    def _log2(self, env, instance, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def _log3(self, env, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def _kind(self, name):
        t = self.vars[name].type
        return {"Real": "f", "Float64": "f", "Integer": "i", "Int32": "i", "Boolean": "b"}[t]

    def set(self, name, value):
        vr = [self.vars[name].valueReference]
        kind, f = self._kind(name), self.fmu
        if kind == "f":
            (f.setFloat64 if self.fmi3 else f.setReal)(vr, [float(value)])
        elif kind == "i":
            (f.setInt32 if self.fmi3 else f.setInteger)(vr, [int(value)])
        else:
            f.setBoolean(vr, [bool(value)])

    def set_string(self, name, value):
        """Sets a String variable (the controller's `mission_file`)."""
        self.fmu.setString([self.vars[name].valueReference], [value])

    def get_string(self, name):
        """The text of a String variable."""
        v = self.fmu.getString([self.vars[name].valueReference])[0]
        return v.decode("utf-8") if isinstance(v, bytes) else v

    def get(self, name):
        vr = [self.vars[name].valueReference]
        kind, f = self._kind(name), self.fmu
        if kind == "f":
            return (f.getFloat64 if self.fmi3 else f.getReal)(vr)[0]
        if kind == "i":
            return (f.getInt32 if self.fmi3 else f.getInteger)(vr)[0]
        return bool(f.getBoolean(vr)[0])

    def init(self, start_time=0.0):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=start_time)
        else:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            try:
                self.fmu.freeInstance()
            finally:
                if self._remove_unzipped is not None:
                    self._remove_unzipped()


def exchange(ctrl, plant):
    """One communication point: sensors to the controller, its wheel command to the plant."""
    for n in SENSORS:
        ctrl.set(n, plant.get(n))
    for n in COMMANDS:
        plant.set(n, ctrl.get(n))


def set_leg(ctrl, start, end, line_number):
    """Gives the controller the leg from `start` to `end` (lat, lon degrees)."""
    ctrl.set("line_start_lat_deg", start[0])
    ctrl.set("line_start_lon_deg", start[1])
    ctrl.set("line_end_lat_deg", end[0])
    ctrl.set("line_end_lon_deg", end[1])
    ctrl.set("line_number", line_number)


def drive_leg(ctrl, plant, tick, dt, max_ticks, on_tick=None):
    """Runs the coupled pair from control tick `tick` until the controller reports the leg
    done (state 4) or `max_ticks` more ticks have passed. Every tick calls
    `on_tick(tick, t)` after the exchange (when the outputs of both are those of time t).
    Returns the tick at which the leg was done (the pair stands at it, not yet stepped).
    """
    for _ in range(max_ticks):
        t = tick * dt
        exchange(ctrl, plant)
        if on_tick is not None:
            on_tick(tick, t)
        if ctrl.get("state") == 4:
            return tick
        ctrl.step(t, dt)
        plant.step(t, dt)
        tick += 1
    raise RuntimeError(f"the leg was not done after {max_ticks} ticks (t = {tick * dt:.1f} s)")


def drive_mission(ctrl, plant, dt, max_ticks, on_tick=None):
    """Runs the coupled pair, the controller in `mission_file` mode, from tick 0 until the
    controller reports the mission complete or `max_ticks` ticks have passed; `on_tick(tick, t)`
    as in `drive_leg`. Returns the tick at which the mission completed (not yet stepped)."""
    for tick in range(max_ticks):
        t = tick * dt
        exchange(ctrl, plant)
        if on_tick is not None:
            on_tick(tick, t)
        if ctrl.get("mission_complete"):
            return tick
        ctrl.step(t, dt)
        plant.step(t, dt)
    raise RuntimeError(f"the mission was not complete after {max_ticks} ticks")
