"""MAVLink 2 signing against the real `tramline run`, with pymavlink's signing (docs/signing.md).

The key comes from `tramline keygen`. The pymavlink connection is set up with the key and no
allow_unsigned_callback, so every bridge message it hands us has verified; frames that must be
unsigned, wrongly signed or replayed are packed by separate pymavlink encoders and written on the
same socket. Each test starts its own bridge on a free loopback UDP port (an untrusted link).
"""

import hashlib
import os
import stat
import subprocess
import threading
import time

import pytest

import mavlink_helpers
from conftest import free_port
from mavlink_helpers import Bridge, mavlink

GUIDED = 15
HOLD = 4
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def keygen(tramline_bin, path, *extra, input=None):
    return subprocess.run(
        [str(tramline_bin), "keygen", "--out", str(path), *extra],
        capture_output=True, text=True, timeout=30, input=input,
    )


def encoder(key, link_id):
    """A pymavlink encoder from 255/190 that signs with `key` (None: unsigned)."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    return mav


def texts_until(bridge, want, timeout=10.0):
    """STATUSTEXTs until one contains `want` (returns it) or the deadline (returns None)."""
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = bridge.recv("STATUSTEXT", max(0.1, deadline - time.monotonic()))
        if m is None:
            break
        seen.append(m.text)
        if want in m.text:
            return m.text
    return None


@pytest.fixture
def signed(tramline_bin, tmp_path):
    key_file = tmp_path / "signing.key"
    r = keygen(tramline_bin, key_file)
    assert r.returncode == 0, r.stderr
    key = key_file.read_bytes()
    b = Bridge(tramline_bin, tmp_path / "state",
               extra=["--signing-key", str(key_file), "--require-signing"])
    try:
        b.start()
        b.conn.setup_signing(key, sign_outgoing=True, link_id=1)
        b.key, b.key_file = key, key_file
        yield b
    finally:
        b.stop()


def heartbeat(bridge, cond=None, timeout=5.0):
    hb = bridge.recv("HEARTBEAT", timeout, cond)
    assert hb is not None, "no (verified) HEARTBEAT"
    return hb


def test_outgoing_frames_are_signed_with_the_key(signed):
    hb = heartbeat(signed)
    assert hb._signed, "pymavlink saw no signature"
    buf = bytes(hb.get_msgbuf())
    assert buf[0] == 0xFD and buf[2] & 0x01, f"incompat flags {buf[2]:#x}"
    # The udpin link is the bridge's first: link id 0.
    assert buf[-13] == 0 == hb._link_id
    assert hashlib.sha256(signed.key + buf[:-6]).digest()[:6] == buf[-6:]
    ts = int.from_bytes(buf[-12:-6], "little")
    now = (time.time() - 1420070400) * 100_000
    assert abs(ts - now) < 60 * 100_000, f"timestamp {ts} vs now {now:.0f}"
    # Reads work unsigned: PARAM_REQUEST_READ is answered.
    plain = encoder(None, 0)
    signed.conn.write(plain.param_request_read_encode(1, 1, b"WP_SPEED", -1).pack(plain))
    pv = signed.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "WP_SPEED")
    assert pv is not None and pv._signed


def test_unsigned_and_wrongly_signed_commands_are_rejected_signed_ones_work(signed):
    assert heartbeat(signed).custom_mode == HOLD
    plain = encoder(None, 0)
    wrong = encoder(os.urandom(32), 2)
    force_arm = (1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)

    # Unsigned: no ACK, nothing changes, counted in a STATUSTEXT.
    signed.conn.write(plain.command_long_encode(*force_arm).pack(plain))
    assert texts_until(signed, "Rejected unsigned COMMAND_LONG (1 so far)")
    signed.conn.write(plain.set_mode_encode(1, 1, GUIDED).pack(plain))
    assert texts_until(signed, "Rejected unsigned SET_MODE (1 so far)")
    # Wrongly signed, likewise.
    signed.conn.write(wrong.command_long_encode(*force_arm).pack(wrong))
    assert texts_until(signed, "Rejected badly signed COMMAND_LONG (1 so far)")
    signed.conn.write(wrong.set_mode_encode(1, 1, GUIDED).pack(wrong))
    assert texts_until(signed, "Rejected badly signed SET_MODE (1 so far)")
    hb = heartbeat(signed)
    assert hb.custom_mode == HOLD and not hb.base_mode & ARMED

    # Signed with the key (the pymavlink connection's own signing): they work.
    arm = signed.conn.mav.command_long_encode(*force_arm).pack(signed.conn.mav)
    signed.conn.write(arm)
    ack = signed.recv("COMMAND_ACK", 5.0, lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert heartbeat(signed, lambda h: h.base_mode & ARMED) is not None
    signed.conn.mav.set_mode_send(1, 1, GUIDED)
    assert heartbeat(signed, lambda h: h.custom_mode == GUIDED).custom_mode == GUIDED

    # Disarm (signed), then replay the captured arm frame: rejected as replayed.
    ack = signed.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert heartbeat(signed, lambda h: not h.base_mode & ARMED) is not None
    signed.conn.write(arm)
    assert texts_until(signed, "Rejected replayed COMMAND_LONG (1 so far)")
    time.sleep(0.3)
    assert not heartbeat(signed).base_mode & ARMED

    code = signed.stop()
    assert code == 0
    log = signed.log.read_text()
    assert "rejected: 2 unsigned, 2 badly signed, 1 replayed" in log, log[-2000:]


def test_setup_signing_over_udp_is_refused(signed):
    new_key = os.urandom(32)
    signed.conn.mav.setup_signing_send(1, 1, list(new_key), int((time.time() - 1420070400) * 100_000))
    assert texts_until(signed, "SETUP_SIGNING refused: untrusted link (1 so far)")
    # The key is unchanged: on disk, and the bridge still signs with it (the connection,
    # which verifies every frame, keeps receiving).
    assert signed.key_file.read_bytes() == signed.key
    hb = heartbeat(signed)
    buf = bytes(hb.get_msgbuf())
    assert hashlib.sha256(signed.key + buf[:-6]).digest()[:6] == buf[-6:]
    signed.stop()
    assert "SETUP_SIGNING accepted 0, refused 1" in signed.log.read_text()


def now_ts():
    return int((time.time() - 1420070400) * 100_000)


def flagged(m):
    """The frame carries a signature (whether or not pymavlink could check it)."""
    return bool(bytes(m.get_msgbuf())[2] & 0x01)


def test_setup_signing_on_a_trusted_link_installs_the_key_and_zero_disables(
        tramline_bin, tmp_path, monkeypatch):
    port = free_port()
    monkeypatch.setattr(mavlink_helpers, "free_port", lambda: port)
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state, extra=["--trusted-link", f"udpin:127.0.0.1:{port}"])
    try:
        b.start()
        assert not flagged(heartbeat(b)), "no key yet: unsigned"
        key = os.urandom(32)
        b.conn.mav.setup_signing_send(1, 1, list(key), now_ts())
        fp = hashlib.sha256(key).hexdigest()[:16]
        assert texts_until(b, f"Signing key {fp} installed")
        key_file = state / "signing.key"
        assert key_file.read_bytes() == key
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        hb = heartbeat(b, flagged)
        buf = bytes(hb.get_msgbuf())
        assert hashlib.sha256(key + buf[:-6]).digest()[:6] == buf[-6:]
        # The all-zero key disables signing and removes the file.
        b.conn.mav.setup_signing_send(1, 1, [0] * 32, 0)
        assert texts_until(b, "Signing disabled")
        assert not key_file.exists()
        assert not flagged(heartbeat(b, lambda h: not flagged(h)))
    finally:
        b.stop()
    assert "SETUP_SIGNING accepted 2, refused 0" in b.log.read_text()


def test_a_serial_link_is_trusted_by_default(tramline_bin, tmp_path):
    # A pty stands for the USB serial port; a thread drains what the bridge writes to it.
    master, slave = os.openpty()
    path = os.ttyname(slave)
    stop = threading.Event()

    def drain():
        while not stop.is_set():
            try:
                if not os.read(master, 4096):
                    return
            except OSError:
                return

    t = threading.Thread(target=drain, daemon=True)
    t.start()
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state, extra=["--mavlink", f"serial:{path}:115200"])
    try:
        b.start()
        key = os.urandom(32)
        enc = encoder(None, 0)
        os.write(master, enc.setup_signing_encode(1, 1, list(key), now_ts()).pack(enc))
        fp = hashlib.sha256(key).hexdigest()[:16]
        assert texts_until(b, f"Signing key {fp} installed")
        assert (state / "signing.key").read_bytes() == key
    finally:
        b.stop()
        stop.set()
        os.close(slave)
        os.close(master)
        t.join(timeout=5)


def test_keygen_file_and_a_too_open_key_is_refused(tramline_bin, tmp_path):
    p = tmp_path / "k" / "signing.key"
    r = keygen(tramline_bin, p)
    assert r.returncode == 0, r.stderr
    assert stat.S_IMODE(p.stat().st_mode) == 0o600 and p.stat().st_size == 32
    assert str(p) in r.stdout and "fingerprint" in r.stdout
    first = p.read_bytes()
    assert first.hex() not in r.stdout
    # Not overwritten without --force.
    r = keygen(tramline_bin, p)
    assert r.returncode == 2 and "--force" in r.stderr
    assert p.read_bytes() == first
    # A passphrase gives SHA-256 of it: what MAVProxy's `signing setup` uses.
    r = keygen(tramline_bin, p, "--force", "--passphrase", "-", input="correct horse\n")
    assert r.returncode == 0, r.stderr
    assert p.read_bytes() == hashlib.sha256(b"correct horse").digest()
    # A key readable by the group: `tramline run` refuses to start and names file and mode.
    os.chmod(p, 0o640)
    r = subprocess.run(
        [str(tramline_bin), "run", "--signing-key", str(p), "--state-dir", str(tmp_path / "s"),
         "--mavlink", "udpin:127.0.0.1:0", "--no-log"],
        capture_output=True, text=True, timeout=30,
    )
    assert r.returncode == 2
    assert "0640" in r.stderr and str(p) in r.stderr, r.stderr
