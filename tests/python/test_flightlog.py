"""The flight log (docs/flightlog.md) read by the Python `mcap` reader, as Foxglove would.

- `tramline sim` and `tramline run` write MCAP files whose per-topic counts equal the writer's
  statistics (the FILE.stats.json sidecar), and every JSON message validates against the
  JSON schema of its channel; the Foxglove channels carry the exact schema names.
- `kill -9` mid-run: `tramline log recover` (and the bridge at its next start) re-index the
  unfinished file, and the reader gets every message written before the kill was seen.
- `tramline replay` of a sim log is bit-identical; with another guidance law it prints another
  XTE table; `tramline report` of a sim log equals that run's own report.json.

Every wait is bounded; every process started is stopped.
"""

import json
import math
import os
import re
import signal
import subprocess
import time
from collections import Counter, defaultdict
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import NonSeekingReader, make_reader

from mavlink_helpers import Bridge, mavlink, small_mission

FOXGLOVE = {
    "/gps/location": "foxglove.LocationFix",
    "/nav/location": "foxglove.LocationFix",
    "/nav/pose": "foxglove.PoseInFrame",
    "/log": "foxglove.Log",
}


def run(cmd, timeout=240, check=True):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)
    if check:
        assert p.returncode == 0, f"{cmd} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
    return p


def read_all(path: Path, seeking=True):
    """(summary, [(schema, channel, message)]) of a log."""
    with open(path, "rb") as f:
        if seeking:
            r = make_reader(f)
            summary = r.get_summary()
            msgs = list(r.iter_messages(log_time_order=False))
        else:
            r = NonSeekingReader(f)
            summary = None
            msgs = list(r.iter_messages(log_time_order=False))
    return summary, msgs


def check_messages(msgs):
    """Schemas validate, timestamps are Unix-epoch ns, sequences count up per channel."""
    validators = {}
    seqs = defaultdict(list)
    for schema, channel, message in msgs:
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        if channel.topic in FOXGLOVE:
            assert schema.name == FOXGLOVE[channel.topic], channel.topic
        v = validators.get(schema.id)
        if v is None:
            s = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(s)
            v = validators[schema.id] = jsonschema.Draft202012Validator(s)
        doc = json.loads(message.data)
        errors = list(v.iter_errors(doc))
        assert not errors, f"{channel.topic} #{message.sequence}: {errors[0].message}"
        # After 2020 and before 2100, in nanoseconds; never 0.
        assert 1.6e18 < message.log_time < 4.1e18, message.log_time
        seqs[channel.topic].append(message.sequence)
    for topic, s in seqs.items():
        assert s == list(range(1, len(s) + 1)), f"{topic}: sequence numbers {s[:5]}…"
    check_covariances(msgs)


def check_covariances(msgs):
    """Every estimate carries the filter's 5×5 covariance: symmetric, its diagonal not
    negative, and its east–north block's larger eigenvalue the square of the estimate's
    position σ."""
    n = 0
    for _, channel, message in msgs:
        if channel.topic != "/nav/estimate":
            continue
        doc = json.loads(message.data)
        p, e = doc["covariance"], doc["estimate"]
        assert len(p) == 25
        assert all(abs(p[5 * i + j] - p[5 * j + i]) <= 1e-12 * (1 + abs(p[5 * i + j]))
                   for i in range(5) for j in range(5)), p
        assert all(p[6 * i] >= 0 for i in range(5)), p
        a, b, d = p[0], p[1], p[6]
        top = (a + d) / 2 + math.sqrt(((a - d) / 2) ** 2 + b * b)
        assert math.isclose(math.sqrt(top), e["position_sigma_m"], rel_tol=1e-6, abs_tol=1e-9), (
            top, e["position_sigma_m"])
        n += 1
    assert n > 0, "no /nav/estimate"


@pytest.fixture(scope="module")
def sim_out(tramline_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    run([tramline_bin, "sim", "--lines", "2", "--length", "10", "--out", out])
    return out


def test_sim_log_counts_equal_the_writers_and_messages_validate(sim_out):
    path = sim_out / "flight.mcap"
    stats = json.loads((sim_out / "flight.mcap.stats.json").read_text())
    summary, msgs = read_all(path)
    counts = Counter(c.topic for _, c, _ in msgs)
    assert dict(counts) == stats["messages"]
    assert sum(counts.values()) == stats["total"]
    # The file's own statistics agree too.
    by_id = {c.id: c.topic for c in summary.channels.values()}
    own = {by_id[k]: v for k, v in summary.statistics.channel_message_counts.items() if v}
    assert own == stats["messages"]
    check_messages(msgs)
    # One step per 100 ms tick, and its record, input and output each once.
    ticks = counts["/autopilot/output"]
    assert ticks > 100
    assert counts["/autopilot/input"] == ticks == counts["/sim/record"] == counts["/gps/fix"]
    assert counts["/gps/location"] == ticks and counts["/nav/pose"] > 0.9 * ticks
    # Metadata and attachments.
    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        names = [a.name for a in r.iter_attachments()]
    assert meta["robot"]["id"] == "sim" and meta["robot"]["version"]
    conf = json.loads(meta["configuration"]["json"])
    assert conf["kind"] == "sim" and conf["trial"]["pattern"]["lines"] == 2
    assert set(names) == {"trial.json", "mission.plan"}
    # A fix for the Map panel where the GPS fix was.
    loc = [json.loads(m.data) for _, c, m in msgs if c.topic == "/gps/location"]
    fix = [json.loads(m.data) for _, c, m in msgs if c.topic == "/gps/fix"]
    assert loc[10]["latitude"] == fix[10]["fix"]["position"]["lat_deg"]
    assert abs(loc[0]["latitude"] - 36.94) < 1e-3


def test_log_info_agrees_with_the_reader(tramline_bin, sim_out):
    info = json.loads(run([tramline_bin, "log", "info", sim_out / "flight.mcap", "--json"]).stdout)
    stats = json.loads((sim_out / "flight.mcap.stats.json").read_text())
    assert info["finished"] is True and info["messages"] == stats["messages"]


def test_replay_of_a_sim_log_is_bit_identical(tramline_bin, sim_out):
    p = run([tramline_bin, "replay", sim_out / "flight.mcap"])
    m = re.search(r"bit-identical: (\d+) of (\d+) steps", p.stdout)
    assert m, p.stdout
    _, msgs = read_all(sim_out / "flight.mcap")
    steps = sum(1 for _, c, _ in msgs if c.topic == "/autopilot/output")
    assert int(m.group(1)) == int(m.group(2)) == steps


def test_replay_with_another_law_prints_another_table(tramline_bin, sim_out):
    p = run([tramline_bin, "replay", sim_out / "flight.mcap", "--guidance", "stanley"])
    m = re.search(r"mean of means: logged ([\d.]+) cm, replayed ([\d.]+) cm", p.stdout)
    assert m, p.stdout
    own = json.loads((sim_out / "report.json").read_text())
    assert float(m.group(1)) == pytest.approx(own["summary"]["mean_of_means_cm"], abs=0.006)
    assert m.group(1) != m.group(2)
    assert "stanley guidance" in p.stdout
    steps = re.search(r"(\d+) of (\d+) steps command other wheel speeds", p.stdout)
    assert steps and int(steps.group(1)) > 0
    # --out is a field log's what-if's; a sim log's replay says what to do instead.
    p = run([tramline_bin, "replay", sim_out / "flight.mcap", "--guidance", "stanley",
             "--out", sim_out / "whatif"], check=False)
    assert p.returncode != 0 and "--out is for a field log's what-if" in p.stderr, p.stderr
    assert not (sim_out / "whatif").exists()


def test_report_from_a_sim_log_equals_the_runs_own(tramline_bin, sim_out, tmp_path):
    run([tramline_bin, "report", sim_out / "flight.mcap", "--out", tmp_path])
    own = json.loads((sim_out / "report.json").read_text())
    again = json.loads((tmp_path / "report.json").read_text())
    assert again == own
    assert (tmp_path / "tracks.csv").read_text() == (sim_out / "tracks.csv").read_text()
    for f in ("tracks.geojson", "tracks.png"):
        assert (tmp_path / f).stat().st_size > 0


def nmea_degrees(value: str, hemi: str) -> float:
    """ddmm.mmmm (or dddmm.mmmm) and N/S/E/W as signed degrees."""
    head, _, _ = value.partition(".")
    d = int(head[:-2])
    deg = d + float(value[len(head) - 2:]) / 60.0
    return -deg if hemi in "SW" else deg


def test_full_stack_sim_records_the_device_bytes(tramline_bin, tmp_path):
    out = tmp_path / "fs"
    p = run([tramline_bin, "sim", "--full-stack", "--lines", "1", "--length", "6", "--out", out])
    assert "0 fixes, 0 headings and 0 commands went missing" in p.stdout, p.stdout
    _, msgs = read_all(out / "flight.mcap")
    check_messages(msgs)
    raw = defaultdict(list)
    for _, c, m in msgs:
        if c.topic.startswith("/raw/"):
            raw[c.topic].append(json.loads(m.data))
    assert set(raw) == {"/raw/gps", "/raw/compass", "/raw/motors"}
    for chunks in raw.values():
        assert all(x["len"] == len(x["text"].encode()) > 0 for x in chunks)

    def stream(topic, direction):
        return "".join(x["text"] for x in raw[topic] if x["direction"] == direction)

    # Every GGA the GPS simulator sent parses back to the fix the autopilot was given.
    ggas = [s.split(",") for s in stream("/raw/gps", "rx").split("\r\n") if s.startswith("$GPGGA")]
    fixes = [json.loads(m.data)["fix"] for _, c, m in msgs if c.topic == "/gps/fix"]
    assert len(ggas) == len(fixes) > 50
    for g, f in zip(ggas, fixes):
        assert abs(nmea_degrees(g[2], g[3]) - f["position"]["lat_deg"]) < 1e-8
        assert abs(nmea_degrees(g[4], g[5]) - f["position"]["lon_deg"]) < 1e-8
    # Every $PTNTHPR heading is a heading the autopilot read (to the sentence's 0.1°).
    hprs = [s.split(",") for s in stream("/raw/compass", "rx").split("\r\n")
            if s.startswith("$PTNTHPR")]
    readings = [json.loads(m.data)["reading"] for _, c, m in msgs if c.topic == "/compass/heading"]
    assert len(hprs) == len(readings) > 50
    for h, r in zip(hprs, readings):
        assert abs(float(h[1]) - r["heading_deg"]) < 0.051
    # The `!M` commands written to the RoboteQ are the logged wheel commands, in order.
    sent = [tuple(map(int, m.groups()))
            for m in re.finditer(r"!M (-?\d+) (-?\d+)\r", stream("/raw/motors", "tx"))]
    logged = [tuple(json.loads(m.data)["roboteq"]) for _, c, m in msgs if c.topic == "/motors/command"]

    def changes(xs):
        return [x for i, x in enumerate(xs) if i == 0 or xs[i - 1] != x]

    assert len(sent) >= len(changes(logged)) > 10
    assert changes(sent)[: len(changes(logged))] == changes(logged)


def test_a_bad_log_is_named(tramline_bin, tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file")
    p = run([tramline_bin, "replay", bad], check=False)
    assert p.returncode != 0 and "x.mcap" in p.stderr and "not an MCAP file" in p.stderr


def only_log(log_dir: Path) -> Path:
    files = [p for p in log_dir.glob("*.mcap") if not p.name.endswith(".recovered.mcap")]
    assert len(files) == 1, files
    return files[0]


def test_run_log_counts_validate_and_record_the_mission(tramline_bin, tmp_path):
    logs = tmp_path / "logs"
    b = Bridge(tramline_bin, tmp_path / "state", extra=["--log-dir", str(logs)])
    try:
        b.start()
        assert b.upload(small_mission()).type == mavlink.MAV_MISSION_ACCEPTED
        ack = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        ack = b.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        done = b.recv("STATUSTEXT", 90.0, lambda m: "Mission complete" in m.text)
        assert done is not None, "the mission did not complete"
    finally:
        assert b.stop() == 0
    path = only_log(logs)
    stats = json.loads(Path(str(path) + ".stats.json").read_text())
    _, msgs = read_all(path)
    counts = Counter(c.topic for _, c, _ in msgs)
    assert dict(counts) == stats["messages"]
    check_messages(msgs)
    events = [json.loads(m.data) for _, c, m in msgs if c.topic == "/vehicle/event"]
    kinds = {(e["kind"], e["to"]) for e in events}
    assert ("arming", "armed") in kinds and ("mode", "AUTO") in kinds
    assert ("mission", "4 items") in kinds
    commands = [json.loads(m.data)["name"] for _, c, m in msgs if c.topic == "/mavlink/in"]
    assert "COMMAND_LONG" in commands and "MISSION_ITEM_INT" in commands
    gps = [json.loads(m.data)["text"] for _, c, m in msgs if c.topic == "/raw/gps"]
    assert any("GGA" in t for t in gps), gps[:3]
    motors = [json.loads(m.data) for _, c, m in msgs if c.topic == "/raw/motors"]
    # The RoboteQ driver commands both channels with `!M left right` and reads the `+` back.
    assert any(x["direction"] == "tx" and re.match(r"!M -?\d+ -?\d+\r", x["text"]) for x in motors)
    assert any(x["direction"] == "rx" and "+" in x["text"] for x in motors)
    # The run loop's changes of the autopilot are there for replay.
    p = run([tramline_bin, "replay", path])
    m = re.search(r"bit-identical: (\d+) of (\d+) steps", p.stdout)
    assert m and m.group(1) == m.group(2) and int(m.group(1)) == counts["/autopilot/output"]
    # The field report: the mission's legs of 6, 2 and 4 m; the 2 m one is a transit.
    run([tramline_bin, "report", path, "--out", tmp_path / "report"])
    rep = json.loads((tmp_path / "report" / "report.json").read_text())
    assert [line["line"] for line in rep["lines"]] == [1, 2]
    assert all(line["n"] >= 10 and line["mean_xte_cm"] < 30 for line in rep["lines"])
    assert rep["config"]["kind"] == "run"
    # A field log off the paper's field: measured from the log, no paper columns.
    assert rep["measured"] == "field_log" and "paper" not in rep["summary"]
    table = run([tramline_bin, "report", path, "--out", tmp_path / "report2"]).stdout
    assert "sim (paper)" not in table and " log " in table and "paper" not in table, table
    # What-if: the simulated plant from the logged start on the logged legs, closed loop.
    p = run([tramline_bin, "replay", path, "--guidance", "stanley", "--json"])
    w = json.loads(p.stdout)["what_if"]
    assert w["logged_ticks"] > 50
    for k in ("simulated_logged", "simulated_changed"):
        assert w[k]["measured"] == "what_if"
        assert [line["line"] for line in w[k]["lines"]] == [1, 2]
        assert w[k]["summary"]["completed"], k
        assert all(line["mean_xte_cm"] < 30 for line in w[k]["lines"])
    assert w["changed_config"]["guidance"] != w["logged_config"]["guidance"]
    assert (w["simulated_changed"]["summary"]["mean_of_means_cm"]
            != w["simulated_logged"]["summary"]["mean_of_means_cm"])
    # The logged AUTO mission (/mission) is driven again through the run loop's executor.
    missions = [json.loads(m.data) for _, c, m in msgs if c.topic == "/mission"]
    assert [i["seq"] for i in missions[-1]["items"]] == [0, 1, 2, 3]
    assert w["executor"] is True and len(w["grounds"]) == 10
    # The compass error the what-if gives its plant, fitted to the GPS course: the SITL's
    # compass has the paper's Table 1 deviation, 9.2° facing north or south and 4.1° east.
    dev = w["compass_error"]["deviation"]
    def delta(deg):
        t = math.radians(deg)
        return (dev["a_deg"] + dev["b_deg"] * math.sin(t) + dev["c_deg"] * math.cos(t)
                + dev["d_deg"] * math.sin(2 * t) + dev["e_deg"] * math.cos(2 * t))
    assert w["compass_error"]["samples"] >= 20, w["compass_error"]
    assert abs(delta(0) - 9.2) < 1.0 and abs(delta(180) - 9.17) < 1.0, dev
    assert abs(delta(90) - 4.11) < 1.5, dev
    # The mission takes as long as the logged one from AUTO (pivots, headland, the run loop's
    # approach): the grounds' median within 35 %. Its XTE: the logged run's mean of means
    # within 5 cm of the grounds' range.
    t_auto = next(e["time_s"] for e in events if e["kind"] == "mode" and e["to"] == "AUTO")
    logged_s = rep["summary"]["duration_s"] - t_auto
    durations = sorted(g["logged"][2] for g in w["grounds"])
    median_s = durations[len(durations) // 2]
    print(f"what-if: mission {median_s:.1f} s (median of {len(durations)} grounds) "
          f"against {logged_s:.1f} s logged from AUTO")
    assert abs(median_s - logged_s) <= 0.35 * logged_s, (median_s, logged_s, durations)
    spread, logged_cm = w["logged_spread"], w["logged"]["summary"]["mean_of_means_cm"]
    print(f"what-if: mean of means {spread['mean']:.2f} ± {spread['sd']:.2f} cm "
          f"({spread['min']:.2f}–{spread['max']:.2f}) against {logged_cm:.2f} cm logged")
    assert spread["min"] - 5.0 <= logged_cm <= spread["max"] + 5.0, (logged_cm, spread)
    text = run([tramline_bin, "replay", path, "--guidance", "stanley"]).stdout
    assert "what-if (simulated plant), the changed autopilot: stanley guidance" in text, text
    assert "over 10 grounds, mean of means: logged autopilot" in text, text
    assert "run through tramline run's mission executor" in text, text
    assert "on rough ground (the paper's lines 1–9)" in text, text
    smooth = json.loads(run([tramline_bin, "replay", path, "--guidance", "stanley", "--json",
                             "--ground", "smooth"]).stdout)["what_if"]
    assert smooth["ground"] == "smooth" and w["ground"] == "rough"
    assert smooth["logged_spread"] != w["logged_spread"]
    # --out needs a change to write the what-if of.
    p = run([tramline_bin, "replay", path, "--out", tmp_path / "nothing"], check=False)
    assert p.returncode != 0 and "give the change with --guidance or --speed" in p.stderr, p.stderr
    assert not (tmp_path / "nothing").exists()
    # --out: the same what-if as JSON, and its picture.
    p = run([tramline_bin, "replay", path, "--guidance", "stanley", "--out", tmp_path / "whatif"])
    assert "whatif.png" in p.stderr, p.stderr
    assert json.loads((tmp_path / "whatif" / "whatif.json").read_text()) == w
    png = (tmp_path / "whatif" / "whatif.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000, len(png)
    assert sorted(x.name for x in (tmp_path / "whatif").iterdir()) == ["whatif.json", "whatif.png"]
    assert text.count(" what-if ") >= 2 and "sim (paper)" not in text
    for f in ("tracks.csv", "tracks.geojson", "tracks.png"):
        assert (tmp_path / "report" / f).stat().st_size > 0


def count_steps_nonseeking(path: Path) -> int:
    """Steps readable in a log being written (no footer yet): up to the first broken record."""
    n = 0
    with open(path, "rb") as f:
        try:
            for _, c, _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += c.topic == "/autopilot/output"
        except Exception:  # noqa: BLE001 - the end of what was flushed
            pass
    return n


def test_kill_9_then_recover_keeps_everything_flushed(tramline_bin, tmp_path):
    logs = tmp_path / "logs"
    state = tmp_path / "state"
    b = Bridge(tramline_bin, state, extra=["--log-dir", str(logs)])
    try:
        b.start()
        path = only_log(logs)
        # At least 5 s of robot time on disk, read while the bridge runs.
        seen = 0
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and seen < 50:
            time.sleep(0.3)
            seen = count_steps_nonseeking(path)
        assert seen >= 50, f"only {seen} steps readable in {path}"
        os.kill(b.proc.pid, signal.SIGKILL)
        b.proc.wait(timeout=10)
    finally:
        b.stop()
    # Unfinished: no footer, and no sidecar.
    assert not Path(str(path) + ".stats.json").exists()
    p = run([tramline_bin, "log", "recover", path])
    rec = path.with_name(path.stem + ".recovered.mcap")
    assert rec.exists() and path.exists(), p.stdout
    summary, msgs = read_all(rec)
    steps = sum(1 for _, c, _ in msgs if c.topic == "/autopilot/output")
    assert steps >= seen
    check_messages(msgs)
    n = int(re.search(r"recovered (\d+) messages", p.stdout).group(1))
    assert n == len(msgs) == sum(summary.statistics.channel_message_counts.values())
    # The bridge repairs it by itself at its next start.
    rec.unlink()
    b = Bridge(tramline_bin, state, extra=["--log-dir", str(logs)])
    try:
        b.start()
    finally:
        assert b.stop() == 0
    assert rec.exists()
    assert "an unfinished log repaired" in b.log.read_text()
    _, again = read_all(rec)
    assert len(again) == len(msgs)
