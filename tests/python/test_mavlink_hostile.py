"""Bad and hostile MAVLink never crashes `tramline run` or changes its state: garbage bytes,
frames with a bad CRC, out-of-range values, a flood; and the TCP server takes several clients.
"""

import os
import random
import socket
import struct
import time

import pytest

from conftest import free_port
from mavlink_helpers import Bridge, mavlink, small_mission


@pytest.fixture
def bridge(tramline_bin, tmp_path):
    b = Bridge(tramline_bin, tmp_path / "state")
    try:
        yield b.start()
    finally:
        b.stop()


def test_garbage_bad_crc_out_of_range_and_flood(bridge):
    assert bridge.upload(small_mission()).type == mavlink.MAV_MISSION_ACCEPTED
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(5)
    try:
        target = ("127.0.0.1", bridge.port)
        for _ in range(2000):
            raw.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), target)
        # A valid frame with its CRC broken: a mode change to AUTO that must not happen.
        m = bridge.conn.mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0)
        frame = bytearray(m.pack(bridge.conn.mav))
        frame[-1] ^= 0xFF
        for _ in range(50):
            raw.sendto(bytes(frame), target)
    finally:
        raw.close()
    # Out-of-range values.
    bridge.conn.mav.param_set_send(1, 1, b"WP_SPEED", float("nan"), mavlink.MAV_PARAM_TYPE_REAL32)
    bridge.conn.mav.param_set_send(1, 1, b"WP_RADIUS", -5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    ack = bridge.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, float("nan"))
    assert ack.result == mavlink.MAV_RESULT_DENIED
    ack = bridge.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 70000)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    ack = bridge.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 1e30, 1000)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    bridge.conn.mav.mission_count_send(1, 1, 65535, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = bridge.recv("MISSION_ACK", 5.0)
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    # A flood of valid requests.
    for _ in range(3000):
        bridge.conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
    # Still alive, still HOLD, disarmed, parameters and mission unchanged.
    time.sleep(0.5)
    hb = bridge.recv("HEARTBEAT", 10.0)
    assert hb is not None and hb.custom_mode == 4
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    bridge.conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    m = bridge.recv("PARAM_VALUE", 10.0, lambda m: m.param_id == "WP_RADIUS")
    assert m is not None and m.param_value == pytest.approx(0.2)
    assert len(bridge.download()) == len(small_mission())
    assert bridge.proc.poll() is None


def test_tcpin_serves_several_clients(tramline_bin, tmp_path):
    port = free_port(socket.SOCK_STREAM)
    b = Bridge(tramline_bin, tmp_path / "state", extra=["--mavlink", f"tcpin:127.0.0.1:{port}"])
    try:
        b.start()
        from pymavlink import mavutil
        clients = []
        for sysid in (250, 251):
            c = None
            for _ in range(50):
                try:
                    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid,
                                                   dialect="ardupilotmega")
                    break
                except OSError:
                    time.sleep(0.1)
            assert c is not None
            clients.append(c)
        for c in clients:
            hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
            assert hb is not None and hb.type == mavlink.MAV_TYPE_GROUND_ROVER
            c.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
            ack = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert ack.target_system == c.source_system
        for c in clients:
            c.close()
    finally:
        b.stop()
