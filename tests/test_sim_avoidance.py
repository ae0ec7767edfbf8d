"""ADS-B avoidance of the simulated vehicle (mavlink_bridge.sim.avoidance): closest approach,
threat levels, escape directions, the mode it takes and gives back, and a head-on encounter
flown over a loopback MAVLink link with and without AVD_ENABLE."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from helpers import ORIGIN
from pymavlink.dialects.v20.ardupilotmega import (
    MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
    MAV_COLLISION_ACTION_HOVER,
    MAV_COLLISION_ACTION_MOVE_HORIZONTALLY,
    MAV_COLLISION_ACTION_MOVE_PERPENDICULAR,
    MAV_COLLISION_ACTION_REPORT,
    MAV_COLLISION_THREAT_LEVEL_HIGH,
    MAV_COLLISION_THREAT_LEVEL_LOW,
    MAV_COLLISION_THREAT_LEVEL_NONE,
    MAV_LANDED_STATE_TAKEOFF,
)
from sim_boot import booted

from adsb.types import Aircraft
from adsb.units import M_PER_FT, MPS_PER_KT
from mavlink_bridge import commands
from mavlink_bridge.adsb_vehicle import adsb_vehicle_fields
from mavlink_bridge.geo import enu_to_geodetic
from mavlink_bridge.link import MavLink
from mavlink_bridge.mission import build_mission
from mavlink_bridge.mission_client import MissionClient
from mavlink_bridge.sim.avoidance import (
    RECOVERY_REMAIN,
    RECOVERY_RESUME,
    RECOVERY_RESUME_IF_AUTO,
    STATE_RECOVERY_S,
    Avoidance,
    Limits,
    Obstacle,
    Obstacles,
    closest_approach_m,
    escape_direction,
    rate,
)
from mavlink_bridge.sim.params import ParamError, Params
from mavlink_bridge.sim.vehicle import SimVehicle

UAV_SCALE = {"AVD_F_TIME": 10, "AVD_F_DIST_XY": 15, "AVD_F_DIST_Z": 10, "AVD_W_TIME": 20,
             "AVD_W_DIST_XY": 40, "AVD_W_DIST_Z": 20}


def limits(**kw: float) -> Limits:
    return Limits.from_params(Params({**UAV_SCALE, "AVD_F_ACTION": 3, "AVD_F_RCVRY": 1, **kw}))


def ob(pos, vel, age_s: float = 0.0, icao: int = 0xABC123) -> Obstacle:
    return Obstacle(icao, np.array(pos, float), np.array(vel, float), age_s)


ZERO = np.zeros(3)


def test_closest_approach_over_the_horizon():
    # Closing head-on from 100 m at 10 m/s: meets in 10 s, after 4 s it is still 60 m off.
    assert closest_approach_m(np.array([100.0, 0]), np.array([-10.0, 0]), 30) == (0.0, 10.0)
    assert closest_approach_m(np.array([100.0, 0]), np.array([-10.0, 0]), 4) == (60.0, 4.0)
    # Opening: the closest is now.
    assert closest_approach_m(np.array([100.0, 0]), np.array([10.0, 0]), 30) == (100.0, 0.0)
    # Passing 7 m to the side.
    d, t = closest_approach_m(np.array([50.0, 7.0]), np.array([-5.0, 0]), 30)
    assert d == pytest.approx(7.0) and t == pytest.approx(10.0)
    # Vertical: crossing levels within the horizon is a closest approach of 0 (ArduPilot's
    # end-of-horizon rule would say 20 m here).
    assert closest_approach_m(np.array([10.0]), np.array([-1.0]), 30)[0] == 0.0


def test_threat_levels():
    lim = limits()
    head_on = rate(ZERO, np.array([5.0, 0, 0]), ob([80, 3, 0], [-5, 0, 0]), lim)
    assert head_on.level == MAV_COLLISION_THREAT_LEVEL_HIGH
    assert head_on.closest_xy_m == pytest.approx(3.0) and head_on.time_to_closest_s == 8.0
    # The same encounter 150 m out: beyond the 10 s threat horizon, inside the warning one.
    assert rate(ZERO, np.array([5.0, 0, 0]), ob([150, 3, 0], [-5, 0, 0]), lim).level == \
        MAV_COLLISION_THREAT_LEVEL_LOW
    # An old report widens the horizon by its age.
    assert rate(ZERO, np.array([5.0, 0, 0]), ob([110, 3, 0], [-5, 0, 0], age_s=2), lim).level \
        == MAV_COLLISION_THREAT_LEVEL_HIGH
    # In trail at the same speed 30 m ahead, or 12 m above while passing: no threat.
    assert rate(ZERO, np.array([5.0, 0, 0]), ob([30, 0, 0], [5, 0, 0]), lim).level == \
        MAV_COLLISION_THREAT_LEVEL_LOW
    assert rate(ZERO, np.array([5.0, 0, 0]), ob([80, 0, 22], [-5, 0, 0]), lim).level == \
        MAV_COLLISION_THREAT_LEVEL_NONE
    # A report over 5 s old is no threat at all.
    assert rate(ZERO, ZERO, ob([5, 0, 0], ZERO, age_s=6), lim).level == \
        MAV_COLLISION_THREAT_LEVEL_NONE


def test_escape_directions():
    # Crossing traffic, perpendicular to its course and away from it.
    d = escape_direction(ZERO, ob([0, 20, 0], [5, 0, 0]), MAV_COLLISION_ACTION_MOVE_HORIZONTALLY)
    assert d is not None and d == pytest.approx([0, -1, 0])
    # Head-on: right of its course. Two vehicles meeting so part to opposite sides.
    a = escape_direction(ZERO, ob([50, 0, 0], [-5, 0, 0]), MAV_COLLISION_ACTION_MOVE_HORIZONTALLY)
    b = escape_direction(np.array([50.0, 0, 0]), ob([0, 0, 0], [5, 0, 0]),
                         MAV_COLLISION_ACTION_MOVE_HORIZONTALLY)
    assert a == pytest.approx([0, 1, 0]) and b == pytest.approx([0, -1, 0])
    # A hovering obstacle is fled straight away from; 3-D keeps the vertical part.
    d = escape_direction(ZERO, ob([3, 0, -4], ZERO), MAV_COLLISION_ACTION_MOVE_PERPENDICULAR)
    assert d == pytest.approx([-0.6, 0, 0.8])
    d = escape_direction(ZERO, ob([3, 0, 4], ZERO), MAV_COLLISION_ACTION_ASCEND_OR_DESCEND)
    assert d == pytest.approx([0, 0, -1])


def step(av: Avoidance, t: float, mode: str, obstacles, lim: Limits):
    return av.update(t, mode, 100.0, ZERO, np.array([5.0, 0, 0]), Obstacles.of(obstacles), lim)


def test_the_mode_it_takes_and_gives_back():
    lim = limits()
    av = Avoidance()
    threat = [ob([60, 2, 0], [-5, 0, 0])]
    d = step(av, 0.0, "AUTO", threat, lim)
    assert d.enter_mode == "AVOID_ADSB" and d.escape_dir is not None and d.notify is not None
    assert av.manoeuvres == 1
    d = step(av, 0.5, "AVOID_ADSB", threat, lim)
    assert d.enter_mode is None and d.escape_dir is not None and d.notify is None  # 1 Hz
    # Clear: the level falls only after STATE_RECOVERY_S at the new level.
    assert step(av, 1.0, "AVOID_ADSB", [], lim).recover_to is None
    d = step(av, STATE_RECOVERY_S + 0.1, "AVOID_ADSB", [], lim)
    assert d.recover_to == "AUTO" and av.level == MAV_COLLISION_THREAT_LEVEL_NONE


def test_a_ground_station_mode_change_is_obeyed():
    lim = limits()
    av = Avoidance()
    threat = [ob([60, 2, 0], [-5, 0, 0])]
    assert step(av, 0.0, "AUTO", threat, lim).enter_mode == "AVOID_ADSB"
    d = step(av, 0.5, "LOITER", threat, lim)  # the ground station took LOITER
    assert d.enter_mode is None and d.escape_dir is None
    assert step(av, 3.0, "LOITER", [], lim).recover_to is None


@pytest.mark.parametrize(("mode", "acts"), [("RTL", True), ("LAND", False), ("AUTO", True)])
def test_it_acts_in_every_mode_but_land(mode: str, acts: bool):
    # ArduCopter's handle_avoidance: no action in LAND, THROW and FLIP; an RTL is escaped
    # from like any other mode, and (AVD_F_RCVRY 1) given back after.
    lim = limits()
    av = Avoidance()
    threat = [ob([60, 2, 0], [-5, 0, 0])]
    d = step(av, 0.0, mode, threat, lim)
    assert (d.enter_mode == "AVOID_ADSB") is acts and av.manoeuvres == int(acts)
    if acts:
        assert step(av, STATE_RECOVERY_S + 0.1, "AVOID_ADSB", [], lim).recover_to == mode


@pytest.mark.parametrize(("recovery", "previous", "expect"), [
    (RECOVERY_RESUME, "GUIDED", "GUIDED"), (RECOVERY_RESUME_IF_AUTO, "GUIDED", None),
    (RECOVERY_RESUME_IF_AUTO, "AUTO", "AUTO"), (RECOVERY_REMAIN, "AUTO", None)])
def test_recovery_choices(recovery, previous, expect):
    lim = limits(AVD_F_RCVRY=recovery)
    av = Avoidance()
    step(av, 0.0, previous, [ob([60, 2, 0], [-5, 0, 0])], lim)
    assert step(av, 5.0, "AVOID_ADSB", [], lim).recover_to == expect


def test_report_only_actions_and_the_minimum_altitude():
    threat = [ob([60, 2, 0], [-5, 0, 0])]
    for lim in (limits(AVD_F_ACTION=MAV_COLLISION_ACTION_REPORT), limits(AVD_F_ALT_MIN=500)):
        av = Avoidance()
        d = step(av, 0.0, "AUTO", threat, lim)
        assert d.enter_mode is None and d.notify is not None and av.manoeuvres == 0
    d = step(Avoidance(), 0.0, "AUTO", threat, limits(AVD_F_ACTION=MAV_COLLISION_ACTION_HOVER))
    assert d.enter_mode == "LOITER" and d.escape_dir is None


def test_avd_parameters_are_checked():
    with pytest.raises(ParamError, match="AVD_F_ACTION"):
        Params({"AVD_F_ACTION": 7})
    assert Params().get("AVD_ENABLE") == 0 and Params().get("AVD_F_RCVRY") == 2  # Copter's


# --- a head-on encounter over MAVLink ----------------------------------------------------

SPEEDUP = 5.0
INTRUDER = 0xC0FFEE


def intruder_aircraft(p_enu: np.ndarray, v_enu: np.ndarray, now_s: float) -> Aircraft:
    lat, lon, alt = enu_to_geodetic(p_enu, ORIGIN)[0]
    gs = math.hypot(v_enu[0], v_enu[1])
    return Aircraft(INTRUDER, lat_deg=float(lat), lon_deg=float(lon), alt_geom_ft=alt / M_PER_FT,
                    alt_baro_ft=alt / M_PER_FT, gs_kt=gs / MPS_PER_KT,
                    track_deg=math.degrees(math.atan2(v_enu[0], v_enu[1])) % 360, vr_fpm=0.0,
                    category=0xB6, last_seen_s=now_s, last_pos_s=now_s)


def booted_vehicle(params: dict[str, float]) -> SimVehicle:
    return booted(SimVehicle("tcpin:127.0.0.1:0", ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m,
                             SPEEDUP, params=params).start())


def start_mission(link: MavLink, alt_m: float) -> None:
    """Upload a mission east at alt_m, arm in GUIDED and start it in AUTO."""
    items = build_mission([[0, 0, alt_m], [300, 0, alt_m]], ORIGIN)
    MissionClient(link).upload(items, verify=True)
    commands.set_mode(link, "GUIDED")
    commands.arm(link)
    commands.set_mode(link, "AUTO")
    commands.mission_start(link)


def fly_head_on(enabled: bool) -> tuple[float, list[str], int, list[tuple[float, str, bool]]]:
    """Fly east at 20 m; an intruder comes the other way 1.5 m to the side. Returns the
    closest the two came, the modes the vehicle flew, the COLLISION messages heard and the
    vehicle's own log of its mode changes."""
    params = {"ADSB_TYPE": 1, "AVD_ENABLE": int(enabled), "AVD_F_ACTION": 3,
              "AVD_F_RCVRY": 1, **UAV_SCALE}
    v = booted_vehicle(params)
    closest = math.inf
    modes: list[str] = []
    collisions = 0
    try:
        with MavLink.open(f"tcp:127.0.0.1:{v.address[1]}", wait_heartbeat_s=10) as link:
            start_mission(link, 20.0)
            deadline = time.monotonic() + 120
            while v.state.e_m < 40.0 or v.state.u_m < 19.0:
                assert time.monotonic() < deadline, v.state
                time.sleep(0.01)
            s0 = v.state
            p0 = np.array([s0.e_m + 110.0, s0.n_m + 1.5, 20.0])
            vel = np.array([-5.0, 0.0, 0.0])
            heard = link.subscribe(["COLLISION"])
            sent_at = -1.0
            while True:
                s = v.state
                t = s.t_s - s0.t_s
                p = p0 + vel * t
                closest = min(closest, float(np.linalg.norm(p - np.array([s.e_m, s.n_m, s.u_m]))))
                if not modes or modes[-1] != s.mode:
                    modes.append(s.mode)
                if t - sent_at >= 0.5:  # 2 Hz of reports, as the bridge forwards at >= 1 Hz
                    fields = adsb_vehicle_fields(intruder_aircraft(p, vel, t), t)
                    assert fields is not None
                    link.send(fields.to_message(link.mav))
                    sent_at = t
                if p[0] < s.e_m - 60.0 and s.mode == "AUTO" and t > 5:
                    break  # well past each other and back on the mission
                assert time.monotonic() < deadline, (s, modes)
                time.sleep(0.01)
            while (m := heard.get(0.0)) is not None:
                collisions += int(m.id) == INTRUDER
            heard.close()
    finally:
        v.stop()
    return closest, modes, collisions, v.mode_log


def test_a_head_on_intruder_is_avoided_and_the_mission_resumes():
    closest, modes, collisions, log = fly_head_on(enabled=True)
    print(f"avoidance on: closest {closest:.1f} m, modes {modes}, {collisions} COLLISION")
    assert "AVOID_ADSB" in modes and modes[-1] == "AUTO"
    assert collisions >= 1
    assert closest > 8.0
    # The vehicle's mode log says who changed the mode: the commands, then the avoidance
    # taking AVOID_ADSB and (AVD_F_RCVRY 1) giving AUTO back, once or more, in time order.
    by_whom = [(mode, by) for _, mode, by in log]
    assert by_whom[:2] == [("GUIDED", False), ("AUTO", False)]
    rest = by_whom[2:]
    assert rest and len(rest) % 2 == 0
    assert rest == [("AVOID_ADSB", True), ("AUTO", True)] * (len(rest) // 2)
    assert [t for t, _, _ in log] == sorted(t for t, _, _ in log)


def test_without_avd_enable_the_same_intruder_passes_within_two_metres():
    closest, modes, collisions, _ = fly_head_on(enabled=False)
    print(f"avoidance off: closest {closest:.1f} m, modes {modes}")
    assert modes == ["AUTO"] and collisions == 0
    assert closest < 2.0


def test_a_vehicle_taking_off_avoids_traffic_over_its_pad():
    # ArduCopter acts in every mode but LAND once off the ground, its takeoff too: a fleet
    # run had a UAV climb from its pad into the one flying over it (1.9 m), its avoidance
    # idle until it was "in the air".
    params = {"ADSB_TYPE": 1, "AVD_ENABLE": 1, "AVD_F_ACTION": 3, "AVD_F_RCVRY": 3,
              **UAV_SCALE}
    v = booted_vehicle(params)
    took: list[tuple[str, int]] = []
    try:
        with MavLink.open(f"tcp:127.0.0.1:{v.address[1]}", wait_heartbeat_s=10) as link:
            start_mission(link, 30.0)
            deadline = time.monotonic() + 60
            sent_at = -1.0
            # Traffic hovering 3 m east of the pad at 30 m, where the takeoff climbs to.
            hover = np.array([3.0, 0.0, 30.0])
            before = v.state
            while (s := v.state).mode != "AVOID_ADSB":
                before = s
                if s.t_s - sent_at >= 0.5:
                    fields = adsb_vehicle_fields(intruder_aircraft(hover, np.zeros(3), s.t_s),
                                                 s.t_s)
                    assert fields is not None
                    link.send(fields.to_message(link.mav))
                    sent_at = s.t_s
                assert time.monotonic() < deadline, s
                time.sleep(0.01)
            took.append((before.mode, before.landed_state))
    finally:
        v.stop()
    # The state just before: the takeoff of its AUTO mission, still climbing.
    assert took == [("AUTO", MAV_LANDED_STATE_TAKEOFF)]
    assert 0.5 < before.rel_alt_m < 29.0
