"""10 000 random FMI call sequences from fmpy on the four real .fmu files (controller and plant,
FMI 2 and FMI 3): random values (NaN and infinities among them), wrong value references, calls
in the wrong order, FMU states saved, restored and (de)serialised, some from random bytes.

The calls run in a child Python process, so that an abort or a crash of the host (a panic
escaping the C ABI, a segfault) shows as the child's signal and is reported, not hidden. The
test asserts the child exited 0 after all 10 000 sequences. Seeded: a failure names the seed
and the sequence, and `python tests/python/test_fmu_random_calls.py FMU_DIR SEED N` replays it.
"""

import math
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SEQUENCES = 10_000
SEED = 20261217
FMUS = ["tramline_controller", "tramline_plant", "tramline_controller_fmi3", "tramline_plant_fmi3"]
# A bounded child: generous, for 2 shared cores under load.
TIMEOUT_S = 300

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.1, 1e-9, 1e300, -1e300, math.nan, math.inf, -math.inf, 5e-324]


def rand_float(rng):
    r = rng.random()
    if r < 0.3:
        return rng.choice(SPECIAL)
    if r < 0.4:
        return rng.uniform(-1e6, 1e6)
    return rng.uniform(-50.0, 50.0)


def rand_vr(rng, n_vars):
    r = rng.random()
    if r < 0.85:
        return rng.randrange(n_vars)
    if r < 0.95:
        return n_vars + rng.randrange(20)
    return rng.choice([2**32 - 1, 2**31, 1000])


def run_child(fmu_dir, seed, n):
    """The child: `n` sequences, then prints `sequences <n>` and exits 0."""
    sys.path.insert(0, str(ROOT / "fmu" / "examples"))
    from fmpy.fmi1 import FMICallException
    from tramline_master import Fmu

    rng = random.Random(seed)
    fmus = []
    for name in FMUS:
        f = Fmu(Path(fmu_dir) / f"{name}.fmu", logging_on=False)
        f.fmu.fmi2FreeInstance(f.fmu.component) if not f.fmi3 else f.fmu.fmi3FreeInstance(f.fmu.component)
        vrs = sorted(v.valueReference for v in f.vars.values())
        fmus.append((f, max(vrs) + 1))
    calls = 0
    refused = 0
    for s in range(n):
        f, n_vars = rng.choice(fmus)
        fmu = f.fmu
        f.messages.clear()
        if rng.random() < 0.03:
            guid = "{00000000-0000-0000-0000-000000000000}"
        else:
            guid = None
        saved_guid = fmu.guid
        if guid is not None:
            fmu.guid = guid
        try:
            if f.fmi3:
                fmu.instantiate(loggingOn=rng.random() < 0.5, logMessage=f._log3)
            else:
                fmu.instantiate(callbacks=f._callbacks, loggingOn=rng.random() < 0.5)
        except Exception:
            # A wrong GUID: NULL from instantiate, which fmpy raises on.
            assert guid is not None, f"sequence {s}: instantiate refused the right GUID: {f.messages}"
            fmu.guid = saved_guid
            continue
        fmu.guid = saved_guid
        assert guid is None, f"sequence {s}: instantiate took a wrong GUID"
        states = []
        t = 0.0
        for _ in range(rng.randint(1, 8)):
            op = rng.randrange(13)
            calls += 1
            try:
                if op == 0:
                    start = rng.choice([0.0, rand_float(rng)])
                    if f.fmi3:
                        fmu.enterInitializationMode(startTime=start)
                    else:
                        fmu.setupExperiment(startTime=start)
                        fmu.enterInitializationMode()
                    t = start
                elif op == 1:
                    fmu.exitInitializationMode()
                elif op in (2, 3):
                    vr = [rand_vr(rng, n_vars) for _ in range(rng.randint(0, 4))]
                    kind = rng.randrange(3)
                    if kind == 0:
                        (fmu.setFloat64 if f.fmi3 else fmu.setReal)(vr, [rand_float(rng) for _ in vr])
                    elif kind == 1:
                        (fmu.setInt32 if f.fmi3 else fmu.setInteger)(
                            vr, [rng.randint(-(2**31), 2**31 - 1) for _ in vr])
                    else:
                        fmu.setBoolean(vr, [rng.random() < 0.5 for _ in vr])
                elif op == 4:
                    vr = [rand_vr(rng, n_vars) for _ in range(rng.randint(0, 4))]
                    kind = rng.randrange(3)
                    if kind == 0:
                        (fmu.getFloat64 if f.fmi3 else fmu.getReal)(vr)
                    elif kind == 1:
                        (fmu.getInt32 if f.fmi3 else fmu.getInteger)(vr)
                    else:
                        fmu.getBoolean(vr)
                elif op in (5, 6, 7):
                    h = rng.choice([0.1, 0.05, rand_float(rng)])
                    cur = t if rng.random() < 0.8 else rand_float(rng)
                    fmu.doStep(currentCommunicationPoint=cur, communicationStepSize=h)
                    t = cur + h
                elif op == 8:
                    fmu.reset()
                    t = 0.0
                elif op == 9:
                    fmu.terminate()
                elif op == 10 and len(states) < 4:
                    states.append(fmu.getFMUState() if f.fmi3 else fmu.getFMUstate())
                elif op == 11 and states:
                    st = rng.choice(states)
                    if rng.random() < 0.5:
                        (fmu.setFMUState if f.fmi3 else fmu.setFMUstate)(st)
                    else:
                        data = (fmu.serializeFMUState if f.fmi3 else fmu.serializeFMUstate)(st)
                        if rng.random() < 0.5 and len(data) > 0:
                            b = bytearray(data)
                            for _ in range(rng.randint(1, 8)):
                                b[rng.randrange(len(b))] = rng.randrange(256)
                            data = bytes(b)
                        if len(states) < 4:
                            states.append(
                                (fmu.deserializeFMUState if f.fmi3 else fmu.deSerializeFMUstate)(data))
                elif op == 12:
                    data = bytes(rng.randrange(256) for _ in range(rng.randint(0, 64)))
                    if len(states) < 4:
                        states.append(
                            (fmu.deserializeFMUState if f.fmi3 else fmu.deSerializeFMUstate)(data))
            except FMICallException:
                refused += 1
        for st in states:
            try:
                (fmu.freeFMUState if f.fmi3 else fmu.freeFMUstate)(st)
            except FMICallException:
                refused += 1
        if f.fmi3:
            fmu.fmi3FreeInstance(fmu.component)
        else:
            fmu.fmi2FreeInstance(fmu.component)
    print(f"sequences {n} calls {calls} refused {refused}", flush=True)


def test_ten_thousand_random_call_sequences_never_abort_the_host(fmu_dir):
    env = dict(os.environ, PYTHONHASHSEED="0")
    p = subprocess.run(
        [sys.executable, __file__, str(fmu_dir), str(SEED), str(SEQUENCES)],
        capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=ROOT,
    )
    tail = (p.stdout + p.stderr)[-3000:]
    if p.returncode < 0:
        raise AssertionError(
            f"the host process died of {signal.Signals(-p.returncode).name} (seed {SEED}):\n{tail}")
    assert p.returncode == 0, f"the child exited {p.returncode} (seed {SEED}):\n{tail}"
    last = p.stdout.strip().splitlines()[-1].split()
    assert last[:2] == ["sequences", str(SEQUENCES)], tail
    calls, refused = int(last[3]), int(last[5])
    # Every sequence made at least one call, and the wrong ones were refused, not ignored.
    assert calls >= SEQUENCES and 0 < refused < calls, last
    print(" ".join(last))


if __name__ == "__main__":
    run_child(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
