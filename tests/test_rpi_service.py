"""The service under faults: the autopilot link drops and comes back, SIGTERM mid-upload,
no dongle; and its parts: telemetry to OwnState, the route bookkeeping."""

from __future__ import annotations

import logging
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from helpers import free_port, wait_until
from pymavlink.dialects.v20 import ardupilotmega as mav2
from sim_boot import booted

from adsb.encode.frames import encode_kind
from adsb.types import Frame, OwnState
from mavlink_bridge.adsb_vehicle import AdsbForwarder
from mavlink_bridge.link import MavLink, parse_connection
from mavlink_bridge.mission_client import compare_missions
from mavlink_bridge.sim.vehicle import SimVehicle
from planner.collision import path_is_clear
from planner.geometry import Box
from rpi.adsb_in import AdsbIn
from rpi.config import RadioConfig, parse_config
from rpi.demo import synthesise_capture
from rpi.flight import avoid, route_mission
from rpi.ownship import ownstate_from_global_position
from rpi.scenario import DEMO_ORIGIN, demo_traffic
from rpi.service import Service
from rpi.status import Health, format_health

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "rpi.cli"]
MAV_CMD_NAV_LAND = 21


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    p = tmp_path_factory.mktemp("cap") / "c.cu8"
    synthesise_capture(p, demo_traffic()[:2], 1.5, np.random.default_rng(3))
    return p


def _cfg(capture, port, tmp, **mission):
    doc = {
        "airspace": {"origin_lat_deg": DEMO_ORIGIN.lat_deg, "origin_lon_deg": DEMO_ORIGIN.lon_deg,
                     "cells": [2, 2, 1], "size_m": [200, 200, 100]},
        "radio": {"source": "file", "file": str(capture), "rate_hz": 2_400_000},
        # 2.5 s: a 1 Hz HEARTBEAT with jitter must not look like a drop while the vehicle
        # boots (the service waits for its GPS fix before the upload is accepted).
        "mavlink": {"connection": f"tcp:127.0.0.1:{port}", "timeout_s": 2.5},
        "outputs": {"avr_port": 0, "beast_port": 0, "sbs_port": 0, "json_port": 0},
        "ownship": {"icao": "A1B2C3", "sink": "none"},
        "mission": {"start_m": [5, 5, 0], "goal_m": [180, 170, 40], **mission},
        "status": {"interval_s": 5.0},
    }
    return doc


def test_link_drops_and_comes_back_and_the_mission_is_restored(capture, tmp_path):
    port = free_port()
    v1 = SimVehicle(f"tcpin:127.0.0.1:{port}", DEMO_ORIGIN.lat_deg, DEMO_ORIGIN.lon_deg, 0.0)
    v1.start()
    svc = Service(parse_config(_cfg(capture, port, tmp_path)), tty=False)
    svc.start()
    t = threading.Thread(target=svc.run, daemon=True)
    t.start()
    v2 = None
    try:
        wait_until(lambda: svc.uploaded, 60, "the first upload")
        held = v1.mission
        assert held and held[-1].command == MAV_CMD_NAV_LAND
        v1.stop()  # the autopilot goes away (reboot, cable)
        wait_until(lambda: svc.health.link == "lost - retrying", 30, "the service to see the drop")
        # (At least one: a connection torn down mid-heartbeat may be seen to drop twice.)
        drops = svc.record.link_drops
        assert drops >= 1
        frames_before = svc.record.frames
        v2 = SimVehicle(f"tcpin:127.0.0.1:{port}", DEMO_ORIGIN.lat_deg, DEMO_ORIGIN.lon_deg, 0.0,
                        speedup=5.0)
        v2.start()  # back, but with an empty mission and booting again, as after a reboot
        wait_until(lambda: svc.health.link.startswith("up"), 60, "the link to come back")
        wait_until(lambda: len(v2.mission) == len(held), 60, "the mission to be restored")
        assert compare_missions(held, v2.mission, skip_home=True) == []
        assert any("uploading again" in e for e in svc.record.events)
        assert svc.record.frames >= frames_before  # ADS-B IN kept its traffic throughout
        assert svc.record.link_drops == drops  # the link stayed up once back
        assert len(svc.table) == 2
    finally:
        svc.stop()
        t.join(timeout=10)
        if v2 is not None:
            v2.stop()
        v1.stop()
    assert not t.is_alive()


def test_sigterm_mid_upload_leaves_no_half_mission(capture, tmp_path):
    port = free_port()
    v = SimVehicle(f"tcpin:127.0.0.1:{port}", DEMO_ORIGIN.lat_deg, DEMO_ORIGIN.lon_deg, 0.0)
    booted(v.start())  # past its GPS fix: this test is about an upload that gets going
    cfg = tmp_path / "bridge.toml"
    doc = _cfg(capture, port, tmp_path)
    cfg.write_text(_toml(doc))
    proc = subprocess.Popen([*CLI, "run", "--config", str(cfg)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: v.received["MISSION_COUNT"] > 0, 90, "the upload to begin")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        held = v.mission
        v.stop()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    # The upload in progress was finished, not cut: the whole mission, ending in LAND.
    assert len(held) > 3 and held[-1].command == MAV_CMD_NAV_LAND
    assert [it.seq for it in held] == list(range(len(held)))


def test_no_dongle_is_a_clear_error_and_nonzero_exit(tmp_path):
    cfg = tmp_path / "bridge.toml"
    cfg.write_text('[airspace]\norigin_lat_deg = 52.0\norigin_lon_deg = 4.0\n'
                   '[ownship]\nicao = "A1B2C3"\n[radio]\nsource = "rtlsdr"\ndevice = 7\n')
    r = subprocess.run([*CLI, "run", "--config", str(cfg)], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1
    assert "rtlsdr" in r.stderr and "device index 7" in r.stderr
    assert "Traceback" not in r.stderr


def test_unplugged_dongle_is_reported_and_retried():
    a = AdsbIn(RadioConfig(source="rtlsdr", device=7, retry_s=0.05))
    a.start()  # as after an unplug: the reader re-opens the dongle on its own
    try:
        wait_until(lambda: a.state == "no dongle - retrying", 30, "the retry state")
        assert a._thread is not None and a._thread.is_alive()
    finally:
        a.stop()


def test_check_validates_config_and_buildings(tmp_path, capture):
    b = tmp_path / "b.json"
    b.write_text('{"static_obstacles": [{"min": [0, 0, 0], "size": [20, 20, 30]}]}')
    doc = _cfg(capture, 5760, tmp_path)
    doc["obstacles"] = {"file": str(b)}
    cfg = tmp_path / "bridge.toml"
    cfg.write_text(_toml(doc))
    r = subprocess.run([*CLI, "run", "--config", str(cfg), "--check"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    # The start (5, 5, 0) stands inside the building: refused, naming the field.
    assert r.returncode == 2 and "mission.start_m" in r.stderr and "Traceback" not in r.stderr
    b.write_text('{"static_obstacles": [{"min": [50, 50, 0], "size": [20, 20, 30]}]}')
    r = subprocess.run([*CLI, "run", "--config", str(cfg), "--check"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "1 buildings" in r.stdout


def test_global_position_int_becomes_an_own_state():
    msg = mav2.MAVLink_global_position_int_message(
        1000, 523560000, 49520000, 120_500, 100_000, 300, -400, -250, 12000)
    s = ownstate_from_global_position(msg, 0xA1B2C3, "UAV001", 12.5)
    assert (s.lat_deg, s.lon_deg) == (52.356, 4.952)
    assert s.alt_ft == pytest.approx(120.5 / 0.3048)
    assert s.gs_kt == pytest.approx(5.0 * 3600 / 1852)  # 3 m/s north, 4 m/s west
    assert s.track_deg == pytest.approx(360 - 53.13, abs=0.01)
    assert s.vr_fpm == pytest.approx(2.5 * 60 / 0.3048)  # vz is down, vr is up
    assert not s.on_ground and s.callsign == "UAV001" and s.t_s == 12.5


def test_avoid_detours_only_the_conflicting_leg_and_keeps_the_flown_part(two_cells):
    air, params, route = two_cells
    wps = route.waypoints()
    j = route.offsets()[1]
    seg = (wps[j + 3] + wps[j + 4]) / 2
    box = Box(tuple(seg - 8), (16.0, 16.0, 16.0))
    assert not path_is_clear(wps, [box], params.margin_m)
    new, info = avoid(route, air, 2, wps[1] + 0.5 * (wps[2] - wps[1]), "bird", box, [],
                      params, np.random.default_rng(2))
    assert info is not None and info.cells == [2]
    new_wps = new.waypoints()
    assert path_is_clear(new_wps[2:], [box, *air.static], params.margin_m)
    np.testing.assert_array_equal(new.legs[0].waypoints, route.legs[0].waypoints)
    assert min(info.changed_waypoints) > j
    items, layout = route_mission(new, DEMO_ORIGIN, frame="relative", end="land",
                                  home_item=True)
    assert layout.count == len(items) == len(new_wps) - 1 + 3


def _toml(doc: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\\\", "\\\\\\\\") + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines = []
    for sect, tab in doc.items():
        lines.append(f"[{sect}]")
        lines += [f"{k} = {val(v)}" for k, v in tab.items()]
    return "\n".join(lines) + "\n"


def test_toml_helper_round_trips():
    import tomllib

    doc = {"a": {"s": "x", "n": [1, 2.5], "b": True}}
    assert tomllib.loads(_toml(doc)) == doc


def test_ssp_window_reroutes_the_tail_when_a_cell_fills_up(three_by_two):
    from rpi.flight import window_reroute

    air, params, route, goal = three_by_two
    assert route.cells == [1, 2, 3, 6]  # ties go x first
    counts = np.zeros(6, int)
    assert window_reroute(route, air, 1, counts, goal, params, np.random.default_rng(2)) is None
    counts[2 - 1] = 4  # the ground station now counts four UAVs in cell 2
    new = window_reroute(route, air, 1, counts, goal, params, np.random.default_rng(2))
    assert new is not None
    assert new.cells[0] == 1 and 2 not in new.cells and new.cells[-1] == 6
    w0, w1 = route.waypoints(), new.waypoints()
    np.testing.assert_array_equal(w1[:2], w0[:2])  # what was flown, and the target, stay
    assert np.allclose(w1[-1], goal)


@contextmanager
def _service_behind_relay(capture, tmp_path, speedup: float, broadcast_port: int | None = None,
                          timeout_s: float = 0.8, ownship_sink=None):
    """A vehicle on UDP, a relay that can cut the radio link, and the service flying through it
    (its own-ship frames to ownship_sink when given)."""
    from lossy_relay import LossyRelay

    v = SimVehicle("udpin:127.0.0.1:0", DEMO_ORIGIN.lat_deg, DEMO_ORIGIN.lon_deg, 0.0,
                   speedup=speedup, speed_m_s=6.0)
    v.start()
    relay = LossyRelay(v.address[1], drop=0.0, dup=0.0).start()
    doc = _cfg(capture, 0, tmp_path, autostart=True)
    doc["mavlink"] = {"connection": f"udpout:127.0.0.1:{relay.port}", "timeout_s": timeout_s}
    if broadcast_port is not None:
        doc["broadcast"] = {"listen": f"udp:127.0.0.1:{broadcast_port}"}
    svc = Service(parse_config(doc), tty=False, exit_when_done=True, ownship_sink=ownship_sink)
    svc.start()
    t = threading.Thread(target=svc.run, daemon=True)
    t.start()
    try:
        yield v, relay, svc
    finally:
        svc.stop()
        t.join(timeout=10)
        relay.stop()
        v.stop()


def test_link_outage_in_flight_the_vehicle_flies_on_and_the_service_resumes(capture, tmp_path):
    with _service_behind_relay(capture, tmp_path, speedup=6.0) as (v, relay, svc):
        wait_until(lambda: svc.started and svc.next_index >= 2, 60, "the flight to begin")
        relay.drop = 1.0  # the telemetry radio goes out of range, both ways
        wait_until(lambda: svc.health.link == "lost - retrying", 30, "the service to see the drop")
        time.sleep(0.5)
        relay.drop = 0.0
        wait_until(lambda: svc.health.link.startswith("up"), 60, "the link to come back")
        wait_until(lambda: svc.record.goal_reached, 120, "the goal")
        state = v.state
    rec = svc.record
    assert rec.link_drops >= 1
    assert any("mission check after reconnect: the vehicle holds our mission" in e
               for e in rec.events)
    assert rec.goal_reached
    assert np.hypot(state.e_m - 180, state.n_m - 170) < 2.0


def test_goal_reached_while_the_link_was_down_is_seen_when_it_comes_back(capture, tmp_path):
    with _service_behind_relay(capture, tmp_path, speedup=10.0) as (v, relay, svc):
        wait_until(lambda: svc.started and svc.next_index >= 1, 60, "the flight to begin")
        relay.drop = 1.0  # out of range until the vehicle has landed at the goal
        wait_until(lambda: v.state.mission_state == 5 and v.state.u_m < 0.5, 120, "the landing")
        assert not svc.record.goal_reached  # MISSION_ITEM_REACHED went nowhere
        relay.drop = 0.0
        wait_until(lambda: svc.done, 60, "the service to see the mission complete")
    assert svc.record.goal_reached and svc.health.plan == "mission complete"


def test_a_failed_in_flight_update_is_sent_again_and_the_vehicle_resumes(capture, tmp_path):
    """The mission exchange of an in-flight update is lost after the vehicle was put on hold
    (LOITER): the service must send the update again until it is taken, not leave the
    vehicle hovering on its route with nobody resuming it (a fleet run found one that did)."""
    from rpi.broadcast import encode_broadcast, send_broadcast
    from rpi.scenario import broadcast_obstacle

    bport = free_port(socket.SOCK_DGRAM)
    requests = {mav2.MAVLINK_MSG_ID_MISSION_REQUEST, mav2.MAVLINK_MSG_ID_MISSION_REQUEST_INT}
    sent: list[float] = []  # when each own-ship frame was scheduled (monotonic)
    with _service_behind_relay(capture, tmp_path, speedup=3.0, broadcast_port=bport,
                               timeout_s=2.5,
                               ownship_sink=lambda f: sent.append(time.monotonic())) as (
                                   v, relay, svc):
        wait_until(lambda: svc.started and svc.next_index >= 1, 60, "the flight to begin")
        route = svc.route
        assert route is not None
        box = broadcast_obstacle(route.waypoints(), route.offsets()[1:], svc.next_index + 3,
                                 size_m=4.0, margin_m=svc.params.margin_m)
        assert box is not None
        relay.block_down = requests  # the vehicle's item requests never reach the service
        send_broadcast("127.0.0.1", bport, encode_broadcast({"gs-bird-1": box}))
        wait_until(lambda: v.autopilot.mode == "LOITER", 60, "the update's hold")
        held_at = time.monotonic()
        wait_until(lambda: any("in-flight update failed" in e for e in svc.record.events), 60,
                   "the in-flight update to fail")
        failed_at = time.monotonic()
        assert v.autopilot.mode == "LOITER"  # the update's hold, and nothing resumed it yet
        # While the loop waited on the vehicle's requests, ADS-B OUT went on (fed from the
        # link's reader thread): DO-260B's airborne position and velocity at 2 Hz each.
        during = [t for t in sent if held_at + 0.5 <= t <= failed_at]
        assert failed_at - held_at > 3.0
        assert len(during) >= 2.0 * (failed_at - held_at - 0.5), (len(during), failed_at - held_at)
        relay.block_down = set()
        wait_until(lambda: any("in-flight update taken on try" in e for e in svc.record.events),
                   60, "the update to be sent again and taken")
        assert v.autopilot.mode == "AUTO"
        wait_until(lambda: svc.record.goal_reached, 120, "the goal")
    final = svc.record.route
    assert final is not None and final is not route
    assert path_is_clear(final.waypoints()[svc.record.replans[-1].changed_waypoints[0]:],
                         [box], svc.params.margin_m)


def test_an_in_flight_update_is_read_back_in_flight_and_a_difference_is_put_right(capture,
                                                                                  tmp_path):
    """mission.check_updates "flying" (the default): the vehicle holds only for the upload,
    the read-back follows once it flies again, and a mission that came back different is
    sent again, read back that time before the vehicle resumes."""
    from dataclasses import replace

    from rpi.broadcast import encode_broadcast, send_broadcast
    from rpi.scenario import broadcast_obstacle

    bport = free_port(socket.SOCK_DGRAM)
    check = "mission check after the in-flight update"
    with _service_behind_relay(capture, tmp_path, speedup=2.0, broadcast_port=bport,
                               timeout_s=2.5) as (v, relay, svc):
        wait_until(lambda: svc.started and svc.next_index >= 1, 60, "the flight to begin")
        route = svc.route
        assert route is not None
        box = broadcast_obstacle(route.waypoints(), route.offsets()[1:], 4, size_m=4.0,
                                 margin_m=svc.params.margin_m)
        assert box is not None
        modes_before = len(v.mode_log)
        relay.block_down = {mav2.MAVLINK_MSG_ID_MISSION_COUNT}  # no read-back can begin
        send_broadcast("127.0.0.1", bport, encode_broadcast({"gs-bird-2": box}))
        # The update: LOITER, upload, AUTO, all without a read-back.
        wait_until(lambda: [(m, by) for _, m, by in v.mode_log[modes_before:]]
                   == [("LOITER", False), ("AUTO", False)], 60, "the update's hold and resume")
        wait_until(lambda: svc.record.replans, 30, "the update to be recorded")
        assert not any(check in e and "failed" not in e for e in svc.record.events)
        ours = v.mission
        # What the read-back is for: the vehicle's copy is not ours (its last item 11 m off).
        with v.locked() as ap:
            ap.store.replace(mav2.MAV_MISSION_TYPE_MISSION,
                             [*ours[:-1], replace(ours[-1], x=ours[-1].x + 1000)])
            ap.sync_plan()
        relay.block_down = set()
        wait_until(lambda: any(check in e and "uploading again" in e
                               for e in svc.record.events), 60, "the difference to be found")
        wait_until(lambda: svc.record.goal_reached, 120, "the goal")
    assert compare_missions(ours, v.mission, skip_home=True) == []
    # The mission sent again was read back while the vehicle held: no check after it.
    checks = [e for e in svc.record.events if check in e and "failed" not in e]
    assert len(checks) == 1 and "uploading again" in checks[0], checks
    assert not any("in-flight update failed" in e for e in svc.record.events)


def test_a_replan_due_as_the_mission_starts_waits_for_the_takeoff(capture, tmp_path):
    """The route is checked as the mission starts (SSP's window on the first cell entry, the
    sudden obstacles). An update then, the vehicle still on its pad, held it in LOITER on the
    ground: ArduPilot refuses AUTO there past NAV_TAKEOFF ("Auto: Missing Takeoff Cmd"), and
    the service retried forever (a fleet run had 38 such refusals). The update waits until
    the takeoff is done."""
    from rpi.broadcast import encode_broadcast, send_broadcast
    from rpi.scenario import broadcast_obstacle

    bport = free_port(socket.SOCK_DGRAM)
    with _service_behind_relay(capture, tmp_path, speedup=6.0, broadcast_port=bport,
                               timeout_s=2.5) as (v, relay, svc):
        wait_until(lambda: svc.uploaded, 60, "the upload")
        assert not svc.started  # the vehicle boots for ~25 sim s before it can arm
        route = svc.route
        assert route is not None
        box = broadcast_obstacle(route.waypoints(), route.offsets()[1:], 3, size_m=4.0,
                                 margin_m=svc.params.margin_m)
        assert box is not None
        send_broadcast("127.0.0.1", bport, encode_broadcast({"gs-bird-0": box}))
        wait_until(lambda: svc.record.replans, 90, "the re-plan")
        wait_until(lambda: svc.record.goal_reached, 120, "the goal")
    assert svc.record.replans[0].obstacle_id == "gs-bird-0"
    assert not any("in-flight update failed" in e for e in svc.record.events)
    # The update's hold came in the air, after the takeoff.
    (t_hold,) = [t for t, m, _ in v.mode_log if m == "LOITER"]
    assert t_hold > min(t for t, m, _ in v.mode_log if m == "AUTO")


def test_file_replay_can_be_paced_like_a_live_dongle(capture):
    secs = capture.stat().st_size / 2 / 2_400_000
    a = AdsbIn(RadioConfig(source="file", file=capture, rate_hz=2_400_000.0, realtime=True))
    t0 = time.monotonic()
    a.open().start()
    try:
        assert a.eof.wait(30)
    finally:
        a.stop()
    assert time.monotonic() - t0 >= 0.9 * secs
    frames = a.drain()
    assert len(frames) == a.stats.accepted > 10
    assert a.state == "replay done"


def test_a_refused_adsb_vehicle_send_is_counted_logged_and_shown(capture, caplog):
    port = free_port()
    svc = Service(parse_config(_cfg(capture, port, None)), tty=False)
    t = time.time()
    near = OwnState(icao=0x4CA123, lat_deg=DEMO_ORIGIN.lat_deg + 0.01,
                    lon_deg=DEMO_ORIGIN.lon_deg + 0.01, alt_ft=1500.0)
    for kind in ("pos_even", "pos_odd"):
        data = encode_kind(near, kind)
        assert data is not None
        svc.table.update(Frame(data=data, t_s=t))
    assert [ac.lat_deg is not None for ac in svc.table.aircraft()] == [True]
    # A link that was never opened refuses every send with a LinkError; its heartbeat is
    # fresh, so the service believes it alive and forwards.
    link = MavLink(parse_connection(f"tcp:127.0.0.1:{port}"))
    link.last_heartbeat_s = time.monotonic()
    svc.link, svc.forwarder = link, AdsbForwarder(link, None)
    with caplog.at_level(logging.WARNING, logger="adsb_bridge.service"):
        svc._forward_traffic(t)
    assert svc.health.forward_failures == 1
    assert "ADSB_VEHICLE forwarding failed (1 so far)" in caplog.text
    assert "forward failures 1" in format_health(svc.health)
    assert "forward failures" not in format_health(Health())


def test_file_replay_gives_the_same_frames_on_1_and_n_decoding_workers(capture):
    got = []
    for n in (1, 2):
        a = AdsbIn(RadioConfig(source="file", file=capture, rate_hz=2_400_000.0, workers=n))
        a.open().start()
        try:
            assert a.eof.wait(60)
        finally:
            a.stop()
        assert a.stats.workers == n
        got.append([(f.data, f.t_s) for f in a.drain()])
    assert len(got[0]) > 10 and got[0] == got[1]


def test_autostart_right_after_boot_waits_shows_why_and_flies(capture, tmp_path):
    """`run` with autostart against a vehicle that has just booted (readiness on, a long boot
    so the service surely meets it): the arm waits for the EKF with the autopilot's reason
    shown, then the mission flies."""
    port = free_port()
    v = SimVehicle(f"tcpin:127.0.0.1:{port}", DEMO_ORIGIN.lat_deg, DEMO_ORIGIN.lon_deg, 0.0,
                   speedup=8.0, speed_m_s=8.0, ready_after_s=60.0).start()
    svc = Service(parse_config(_cfg(capture, port, tmp_path, autostart=True)), tty=False,
                  exit_when_done=True)
    svc.start()
    t = threading.Thread(target=svc.run, daemon=True)
    t.start()
    try:
        wait_until(lambda: svc.done, 120, "the mission to complete")
    finally:
        svc.stop()
        t.join(timeout=10)
        v.stop()
    events = list(svc.record.events)
    # (A plan that takes longer than the GPS fix meets no refused upload: either is right, but
    # a refusal must say what the vehicle reports.)
    assert all("; vehicle: " in e for e in events if "upload failed" in e), events
    assert any("not armable yet" in e and "Need Position Estimate" in e for e in events), events
    assert svc.record.goal_reached and not v.state.armed


def test_realtime_file_replay_plans_after_plan_after_s_not_at_the_end(tmp_path):
    long = tmp_path / "long.cu8"
    synthesise_capture(long, demo_traffic()[:2], 6.0, np.random.default_rng(4))
    doc = _cfg(long, free_port(), tmp_path, plan_after_s=1.0)
    doc["radio"]["realtime"] = True
    svc = Service(parse_config(doc), tty=False)
    svc.start()
    t = threading.Thread(target=svc.run, daemon=True)
    t.start()
    try:
        wait_until(lambda: svc.route is not None, 30, "the first plan")
        assert not svc.adsb_in.eof.is_set()  # planned while the replay still runs, as live
    finally:
        svc.stop()
        t.join(timeout=10)
