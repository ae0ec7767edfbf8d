"""`adsb-bridge fleet` end to end on a small fleet: simulated vehicles flown by the bridge
service over MAVLink, their ADS-B OUT on the shared channel rendered as I/Q and decoded by our
demodulator, the ground station's counts broadcast over loopback UDP."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adsb.channel import LinkBudget
from rpi.cli import main
from rpi.fleet.node import node_config
from rpi.fleet.run import FleetOptions, FleetRun, run_fleet
from rpi.fleet.scenario import build_scenario, pads

# 4 UAVs launched within 5 sim s, flown 5x real time for 120 sim s: every vehicle boots
# (ArduPilot-like: ~25 sim s before it can arm), takes off and flies part of its route.
# Both receiver modes: the ground station's broadcast and an antenna on every UAV.
SMALL = dict(uavs=4, seed=3, launch_window_s=5.0, speedup=5.0, duration_s=120.0, window="on",
             receivers="both")


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[list, list, Path]:
    out = tmp_path_factory.mktemp("fleet")
    records, stats, path = run_fleet(FleetOptions(out_dir=out, **SMALL))  # type: ignore[arg-type]
    return records, stats, path


def test_small_fleet_flies_through_the_channel(small_run: tuple[list, list, Path]) -> None:
    records, stats, path = small_run
    (rec,) = records
    for u in rec.uavs:
        assert u.planned_m is not None and len(u.planned_m) >= 2  # a mission was uploaded
        assert len(u.flown_t_s) > 5  # it took off and was sampled in the air
    q = rec.squitters["ground"]
    assert q.heard > 200  # ~1.3 a UAV a sim second (at 5x it steps and streams at 10 Hz wall)
    assert q.decoded_share > 0.95
    on = rec.squitters["onboard"]  # each UAV hears the 3 others (not itself)
    assert on.heard > 2 * q.heard and on.decoded_share > 0.9
    assert np.nanmedian(rec.picture_error_m["onboard"]) < 20.0
    assert np.nanmedian(rec.picture_error_m["ground"]) < 20.0
    # Late: handed over after the channel was decoded past them (a loop pass stalled > 1 s
    # wall, e.g. while the vehicles boot on a loaded machine).
    assert stats[0].late_bursts <= 0.05 * stats[0].bursts
    assert np.isfinite(rec.min_separation_m) and rec.min_separation_at is not None
    assert not rec.conflicts
    doc = json.loads(path.read_text())
    run = doc["runs"][0]
    assert run["squitters"]["ground"]["decoded"] == q.decoded
    assert len(run["uavs"]) == 4 and all(u["flown_m"] for u in run["uavs"])
    # The UAVs planned with the ground station's decoded counts: while they flew, each one's
    # service held a count >= 1 (itself, at least, as the ground station heard it).
    assert max(run["plan_counts_max"]) >= 1
    assert run["occupancy"]["decoded"]["ground"]["peak"] >= 1
    assert run["cost"]["bursts"] == stats[0].bursts
    mem = run["memory"]  # the fleet's and the channel's resident memory, every 10 sim s
    assert mem["samples"] >= 10 and 50 < mem["start_mib"] <= mem["peak_mib"] < 4096
    assert all(u["events"] for u in run["uavs"])  # each service's own log of its flight
    # Each vehicle's mode changes: its service armed it in GUIDED and started AUTO.
    for u in run["uavs"]:
        assert [m[1:] for m in u["modes"][:2]] == [["GUIDED", "command"], ["AUTO", "command"]]
    ups = run["in_flight_updates"]
    assert ups["count"] == sum(len(u["updates_s"]) for u in run["uavs"])
    assert ups["count"] == 0 or 0 < ups["median_s"] <= ups["max_s"]
    assert (path.parent / "fleet_occupancy.png").stat().st_size > 10_000


def test_the_ground_station_relays_its_traffic_to_every_vehicle(tmp_path: Path) -> None:
    # Ground receiver only: no UAV decodes the channel itself, so what its vehicle hears as
    # ADSB_VEHICLE came from the ground station's relay through its service. At 2x: the
    # channel is decoded about a wall second behind, and traffic older than 5 sim s is not
    # forwarded (ArduPilot drops it), so much faster than real time nothing would arrive.
    opts = FleetOptions(out_dir=tmp_path, uavs=6, seed=3, launch_window_s=2.0, speedup=2.0,
                        duration_s=60.0, window="on", receivers="ground")
    scn = build_scenario(opts.uavs, opts.seed, launch_window_s=opts.launch_window_s)
    rec = FleetRun(scn, opts, True, lambda s: None).run()
    # UAVs 0 and 5 share a start/goal set (pads tens of metres apart); the other sets are
    # further than the forwarding radius (node.FORWARD_RADIUS_M) from them.
    for k, other in ((0, 5), (5, 0)):
        u = rec.uavs[k]
        assert u.traffic_reports > 0, k
        assert scn.icaos[other] in u.traffic_heard and scn.icaos[k] not in u.traffic_heard
    off = node_config(scn, 0, seed=1, vehicle_port=1, broadcast_port=None, window=True,
                      plan_after_s=2.0, avoid=False)
    assert not off.mavlink.forward_adsb and off.traffic.uav_obstacles is False


def test_counts_come_from_what_was_decoded_not_the_truth(tmp_path: Path) -> None:
    """A transmitter so weak that nothing is decoded: the UAVs fly, the truth counts them,
    and yet every count they plan with stays 0 (a truth leak would show here)."""
    opts = FleetOptions(out_dir=tmp_path, budget=LinkBudget(tx_power_dbm=-60.0),
                        **SMALL)  # type: ignore[arg-type]
    scn = build_scenario(opts.uavs, opts.seed, launch_window_s=opts.launch_window_s)
    run = FleetRun(scn, opts, True, lambda s: None)
    rec = run.run()
    assert rec.squitters["ground"].heard > 100
    assert rec.squitters["ground"].decoded == 0
    assert max(rec.true_max) >= 1  # the UAVs were in the air
    assert max(rec.decoded_max["ground"]) == 0
    assert rec.squitters["onboard"].heard > 100 and rec.squitters["onboard"].decoded == 0
    assert max(rec.decoded_max["onboard"]) == 0
    assert run.plan_counts_max and max(run.plan_counts_max) == 0


def test_pads_are_apart_and_clear() -> None:
    scn = build_scenario(50, 1)
    for pts in (scn.starts_m, scn.goals_m):
        d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
        assert d[np.triu_indices(len(pts), 1)].min() >= 9.99
        assert all(scn.airspace.free_point(p, 2.0) for p in pts)
    p = pads(scn.airspace, scn.pairs[0].start_m, 10)
    assert len({scn.airspace.cell_of(q) for q in p}) == 1


def test_the_uavs_of_a_set_fly_their_own_lanes() -> None:
    """Members of one start/goal set share its route's faces: each gets its own lane, and its
    service plans with it (nine lanes; members nine apart, ~180 s apart, share one)."""
    from rpi.fleet.node import node_config
    from rpi.service import Service

    scn = build_scenario(50, 1)
    n_sets = len(scn.pairs)
    for s in range(n_sets):
        members = list(range(s, 50, n_sets))
        lanes = [scn.lanes_m[k] for k in members]
        assert len(set(lanes[:9])) == 9 and lanes[9] == lanes[0]
    cfg = node_config(scn, 7, seed=1, vehicle_port=1, broadcast_port=None, window=True,
                      plan_after_s=2.0)
    svc = Service(cfg, static=list(scn.airspace.static))
    assert (svc.params.lane_right_m, svc.params.lane_up_m) == scn.lanes_m[7] != (0.0, 0.0)


@pytest.mark.parametrize("args, names", [
    (["--uavs", "0"], "--uavs"),
    (["--duration-s", "-1"], "--duration-s"),
    (["--duration-s", "nan"], "--duration-s"),
    (["--speedup", "0"], "--speedup"),
    (["--seed", "-2"], "--seed"),
    (["--receivers", "sky"], "--receivers"),
])
def test_bad_input_exits_2_naming_the_option(args: list[str], names: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        code = main(["fleet", *args])
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and names in err[0]


def test_unwritable_out_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        assert main(["fleet", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0]
