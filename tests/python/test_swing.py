"""The compass swing over MAVLink: MAV_CMD_DO_START_MAG_CAL (42424) on `tramline run` in SITL.

Disarmed it is DENIED (the swing drives). Armed, the robot drives the octagon from where it
stands, fits the 5-coefficient model from GPS course against the raw compass, sets TL_DEV_A..E
and TL_CAL_MODE = 2 (saved in the state directory), reports by STATUSTEXT and returns to HOLD.
The simulated compass carries Table 1's deviation (A 6.630, B 0.062, C -0.021, D 1.065,
E 2.547), which the swing must find.
"""

import pytest

from mavlink_helpers import Bridge, mavlink

MAG_CAL = 42424
TRUTH = {"TL_DEV_A": 6.630, "TL_DEV_B": 0.062, "TL_DEV_C": -0.021, "TL_DEV_D": 1.065,
         "TL_DEV_E": 2.547}


@pytest.fixture
def bridge(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state")
    try:
        yield b.start()
    finally:
        b.stop()


def param(bridge, name):
    bridge.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    m = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == name)
    assert m is not None, f"no PARAM_VALUE for {name}"
    return m.param_value


def set_param(bridge, name, value, kind=mavlink.MAV_PARAM_TYPE_REAL32):
    bridge.conn.mav.param_set_send(1, 1, name.encode(), value, kind)
    m = bridge.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == name)
    assert m is not None and abs(m.param_value - value) < 1e-6, f"{name} not set"


def arm(bridge):
    for _ in range(60):
        ack = bridge.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            return
        bridge.recv("HEARTBEAT", 1.0)
    raise AssertionError("could not arm")


def test_disarmed_mag_cal_is_denied(bridge):
    ack = bridge.command(MAG_CAL)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_DENIED
    t = bridge.recv("STATUSTEXT", 5.0, lambda m: m.text.startswith("MagCal"))
    assert t is not None and "arm first" in t.text


def test_the_swing_finds_the_deviation_and_sets_the_parameters(bridge):
    # Forget the calibration: no model, zero coefficients.
    set_param(bridge, "TL_CAL_MODE", 0, mavlink.MAV_PARAM_TYPE_INT8)
    for name in TRUTH:
        set_param(bridge, name, 0.0)
    arm(bridge)
    ack = bridge.command(MAG_CAL)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    texts, hold = [], False
    # The swing is some 120 s of robot time, 6 s of wall time at --speedup 20.
    for _ in range(20_000):
        m = bridge.recv(["STATUSTEXT", "HEARTBEAT"], 60.0)
        assert m is not None, f"swing stalled; texts {texts}"
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
            assert "failed" not in m.text and "cancelled" not in m.text, texts
        elif any(t.startswith("MagCal done") for t in texts) and m.custom_mode == 4:
            hold = True
            break
    assert hold, texts
    assert any(t.startswith("MagCal: swing, 8 legs") for t in texts), texts
    coeffs = [t for t in texts if t.startswith("MagCal A")]
    assert len(coeffs) == 1, texts
    done = next(t for t in texts if t.startswith("MagCal done"))
    assert "8/8 headings" in done, done
    print(coeffs[0], "|", done)
    rms = float(done.split("rms ")[1].split(" ")[0])
    assert rms < 1.5, done
    for name, want in TRUTH.items():
        got = param(bridge, name)
        print(f"{name} {got:.3f} (true {want})")
        assert abs(got - want) < 0.5, f"{name}: {got:.3f} against {want}"
    assert param(bridge, "TL_CAL_MODE") == 2
    saved = (bridge.state_dir / "params.parm").read_text()
    assert "TL_CAL_MODE 2" in saved, saved
