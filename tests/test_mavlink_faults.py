"""Our client against our simulated vehicle under faults: a UDP relay on 127.0.0.1 drops 20 %
of datagrams both ways and duplicates some; a vehicle that never acks must give a clear
timeout error, not a hang."""

from __future__ import annotations

import time

import pytest
from helpers import ORIGIN
from lossy_relay import LossyRelay

from mavlink_bridge import commands
from mavlink_bridge.link import MavLink
from mavlink_bridge.mission import build_mission
from mavlink_bridge.mission_client import MissionClient, MissionTimeout, compare_missions
from mavlink_bridge.sim.vehicle import SimVehicle
from mavlink_bridge.wpl import write_wpl
from rpi.cli import main


def zigzag(n: int) -> list[list[float]]:
    """n waypoints, 40 m apart east, alternating 15 m north/south, 20-40 m up."""
    return [[40.0 * i, 15.0 * (-1) ** i, 20.0 + (i % 5) * 5.0] for i in range(n)]


@pytest.fixture
def lossy(request):
    seed = getattr(request, "param", 7)
    v = SimVehicle(listen="udpin:127.0.0.1:0", home_lat_deg=ORIGIN.lat_deg,
                   home_lon_deg=ORIGIN.lon_deg, home_alt_m=ORIGIN.alt_m, speedup=20.0).start()
    relay = LossyRelay(v.address[1], drop=0.2, dup=0.05, seed=seed).start()
    link = MavLink.open(f"udpout:127.0.0.1:{relay.port}", wait_heartbeat_s=10)
    yield v, relay, link
    link.close()
    relay.stop()
    v.stop()


@pytest.mark.parametrize("lossy", [7], indirect=True)
def test_upload_and_download_survive_loss_and_duplicates(lossy):
    v, relay, link = lossy
    items = build_mission(zigzag(28), ORIGIN)  # 31 items with home, takeoff and land
    # A lossy radio wants more patience than mavlink.io's 5 retries; the timeouts stay short
    # because loopback answers in microseconds.
    mc = MissionClient(link, timeout_s=0.3, item_timeout_s=0.1, retries=15)
    stats = mc.upload(items, verify=True)
    assert stats.verified_by_download
    held = list(v.mission)
    assert len(held) == len(items)
    got = mc.download()
    assert compare_missions(items, got, skip_home=True) == []
    assert relay.counts["dropped"] > 10 and relay.counts["duplicated"] > 0


def test_fly_to_completion_through_the_lossy_relay(lossy):
    v, relay, link = lossy
    items = build_mission(zigzag(4), ORIGIN)
    mc = MissionClient(link, timeout_s=0.3, item_timeout_s=0.1, retries=15)
    seen = []
    # 20 % lost each way: a command's round trip fails 36 % of the time, so 6 sends in a row
    # all fail 0.2 % of the time (more on a loaded machine); 16 make that 1e-7.
    prog = commands.fly(link, items, client=mc, timeout_s=120, command_retries=15,
                        on_progress=lambda p: seen.append(p.current))
    assert prog.complete
    assert max(s for s in seen if s is not None) == len(items) - 1
    assert relay.counts["dropped"] > 0


def test_never_acking_vehicle_is_a_clear_timeout():
    v = SimVehicle(listen="udpin:127.0.0.1:0", home_lat_deg=ORIGIN.lat_deg,
                   home_lon_deg=ORIGIN.lon_deg, home_alt_m=ORIGIN.alt_m,
                   answer_missions=False).start()
    try:
        with MavLink.open(f"udpout:127.0.0.1:{v.address[1]}", wait_heartbeat_s=10) as link:
            mc = MissionClient(link, timeout_s=0.2, retries=3)
            t0 = time.monotonic()
            with pytest.raises(MissionTimeout, match="upload: no MISSION_REQUEST for seq 0 "
                                                     "from system 1 after 3 retries of 0.2 s"):
                mc.upload(build_mission(zigzag(3), ORIGIN))
            assert time.monotonic() - t0 < 2.0
    finally:
        v.stop()


def test_cli_upload_to_a_never_acking_vehicle_exits_1(tmp_path, capsys):
    v = SimVehicle(listen="udpin:127.0.0.1:0", home_lat_deg=ORIGIN.lat_deg,
                   home_lon_deg=ORIGIN.lon_deg, home_alt_m=ORIGIN.alt_m,
                   answer_missions=False).start()
    path = tmp_path / "m.waypoints"
    write_wpl(path, build_mission(zigzag(3), ORIGIN))
    try:
        rc = main(["upload", "--to", f"udpout:127.0.0.1:{v.address[1]}", "--timeout-s", "0.2",
                   "--retries", "2", str(path)])
    finally:
        v.stop()
    err = capsys.readouterr().err
    assert rc == 1
    assert "no MISSION_REQUEST for seq 0" in err and "Traceback" not in err


def test_cli_no_vehicle_at_all_exits_1(tmp_path, capsys):
    path = tmp_path / "m.waypoints"
    write_wpl(path, build_mission(zigzag(3), ORIGIN))
    rc = main(["upload", "--to", "udpout:127.0.0.1:9", "--heartbeat-timeout-s", "0.3",
               str(path)])
    assert rc == 1
    assert "no HEARTBEAT from an autopilot" in capsys.readouterr().err
