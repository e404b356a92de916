"""`tramline run` against MAVSDK (the mavsdk 4.x native binding, mission_raw plugin): import a
QGroundControl .plan, upload it, arm, start, and wait for `is_mission_finished`.

The bridge sends to MAVSDK's port (`udpout`), as it would to a MAVSDK app on 14540.
"""

import asyncio
import json
import signal
import subprocess

import pytest

from conftest import free_port
from mavlink_helpers import HOME, offset

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402


def plan_file(path):
    pts = [offset(5, 0), offset(5, 2)]
    items = [
        {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": i + 1,
         "frame": 3, "params": [0, 0, 0, None, lat, lon, 0]}
        for i, (lat, lon) in enumerate(pts)
    ]
    plan = {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {"cruiseSpeed": 1.08, "hoverSpeed": 1.08, "firmwareType": 3,
                    "globalPlanAltitudeMode": 1, "vehicleType": 10, "version": 2,
                    "plannedHomePosition": [HOME[0], HOME[1], 0], "items": items},
    }
    path.write_text(json.dumps(plan))
    return path


async def fly(port, plan):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=30.0)
        assert system is not None, "MAVSDK found no autopilot"
        mission = MissionRawAsync(system)
        action = ActionAsync(system)
        try:
            data = await mission.import_qgroundcontrol_mission(str(plan))
            assert len(data.mission_items) >= 2
            await mission.upload_mission(data.mission_items)
            for _ in range(60):
                try:
                    await action.arm()
                    break
                except Exception:  # pre-arm checks may wait for the first estimate
                    await asyncio.sleep(0.5)
            else:
                pytest.fail("could not arm")
            await mission.start_mission()
            for _ in range(600):
                if await mission.is_mission_finished():
                    return True
                await asyncio.sleep(0.2)
            return False
        finally:
            mission.destroy()
            action.destroy()


def test_mavsdk_runs_a_qgc_plan(tramline_bin, tmp_path):
    port = free_port()
    log = open(tmp_path / "bridge.log", "wb")
    proc = subprocess.Popen(
        [str(tramline_bin), "run", "--speedup", "20", "--mavlink", f"udpout:127.0.0.1:{port}",
         "--state-dir", str(tmp_path / "state")],
        stdout=log, stderr=log,
    )
    try:
        finished = asyncio.run(asyncio.wait_for(fly(port, plan_file(tmp_path / "m.plan")), 240))
        assert finished, (tmp_path / "bridge.log").read_text()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()
    text = (tmp_path / "bridge.log").read_text()
    assert "Reached waypoint #1" in text and "Reached waypoint #2" in text, text
    assert "Mission complete" in text, text
