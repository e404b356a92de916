"""Mission files: `tramline mission field` writes the paper's pattern as a .plan, `tramline run
--mission` loads it (or a QGC WPL 110 file), `tramline mission export` reads it back from the
running vehicle; a file that does not parse is refused with its line named.
"""

import json
import subprocess

from conftest import free_port
from mavlink_helpers import Bridge


def run(binary, *args, check=True):
    p = subprocess.run([str(binary), *args], capture_output=True, text=True, timeout=60)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def test_field_plan_loads_and_exports_identically(tramline_bin, tmp_path):
    plan = tmp_path / "field.plan"
    run(tramline_bin, "mission", "field", "--lines", "18", "--length", "30", "--spacing", "0.7",
        "--home", "36.94,30.84", "--bearing", "0", "--out", str(plan))
    doc = json.loads(plan.read_text())
    assert doc["fileType"] == "Plan"
    items = doc["mission"]["items"]
    assert len(items) == 36  # both ends of 18 lines
    assert all(i["command"] == 16 for i in items)
    port = free_port()
    b = Bridge(tramline_bin, tmp_path / "state",
               extra=["--mission", str(plan), "--mavlink", f"udpout:127.0.0.1:{port}"])
    try:
        b.start()
        out = tmp_path / "back.plan"
        run(tramline_bin, "mission", "export", "--from", f"udpin:127.0.0.1:{port}", str(out))
        back = json.loads(out.read_text())["mission"]
        assert back["items"] == items
        assert back["plannedHomePosition"][:2] == doc["mission"]["plannedHomePosition"][:2]
        wp = tmp_path / "back.waypoints"
        run(tramline_bin, "mission", "export", "--from", f"udpin:127.0.0.1:{port}", str(wp))
        lines = wp.read_text().splitlines()
        assert lines[0] == "QGC WPL 110" and len(lines) == 1 + 37
    finally:
        b.stop()
    # The .waypoints file loads in turn.
    b2 = Bridge(tramline_bin, tmp_path / "state2", extra=["--mission", str(wp)])
    try:
        b2.start()
        assert len(b2.download()) == 37
    finally:
        b2.stop()


def test_a_broken_mission_file_is_refused_naming_the_line(tramline_bin, tmp_path):
    wp = tmp_path / "bad.waypoints"
    wp.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t36.94\t30.84\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnorth\t30.84\t0\t1\n")
    p = run(tramline_bin, "run", "--mission", str(wp), "--state-dir", str(tmp_path / "s"),
            "--mavlink", f"udpin:127.0.0.1:{free_port()}", check=False)
    assert p.returncode == 2
    assert "bad.waypoints" in p.stderr and "line 3" in p.stderr, p.stderr
