"""The planner's view of the airspace from ADS-B traffic and ground-station broadcasts (pure).

Aircraft become sudden obstacles: a safety box around the last fix, swept along the velocity
from that fix to `now + lookahead`, so the box covers where the aircraft may be while a plan
made now is flown. Positions are WGS84 on input and local ENU metres on output.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from adsb.types import UAV_CATEGORY, Aircraft
from adsb.units import M_PER_FT, MPS_PER_FPM, MPS_PER_KT
from mavlink_bridge.geo import Origin, geodetic_to_enu
from planner.airspace import Airspace, aec_counts, counts_from_mapping
from planner.geometry import Box, vec3


@dataclass(frozen=True)
class TrafficPolicy:
    """How big a traffic obstacle is and which aircraft count."""

    lookahead_s: float = 20.0
    margin_h_m: float = 30.0
    margin_v_m: float = 15.0
    near_m: float = 2000.0
    stale_s: float = 60.0
    # False: aircraft that say they are UAVs (emitter category B6) are no sudden obstacles;
    # they count per cell (SSP's k2 term) and the autopilot's own ADS-B avoidance keeps
    # clear of them (a fleet's set-up). Unknown categories stay obstacles.
    uav_obstacles: bool = True


def aircraft_alt_m(ac: Aircraft) -> float | None:
    """Height of an aircraft above the WGS84 ellipsoid: geometric if known, else barometric."""
    ft = ac.alt_geom_ft if ac.alt_geom_ft is not None else ac.alt_baro_ft
    return None if ft is None else ft * M_PER_FT


def aircraft_enu(ac: Aircraft, origin: Origin) -> np.ndarray | None:
    """The aircraft's last fix in local ENU metres, or None without a position and altitude."""
    alt_m = aircraft_alt_m(ac)
    if ac.lat_deg is None or ac.lon_deg is None or alt_m is None:
        return None
    return geodetic_to_enu([ac.lat_deg, ac.lon_deg, alt_m], origin)[0]


def velocity_enu_m_s(gs_kt: float, track_deg: float, vr_fpm: float) -> np.ndarray:
    """ENU velocity in m/s from ground speed, track (clockwise from north) and vertical rate."""
    trk = math.radians(track_deg)
    gs_m_s = gs_kt * MPS_PER_KT
    return np.array([gs_m_s * math.sin(trk), gs_m_s * math.cos(trk), vr_fpm * MPS_PER_FPM])


def aircraft_velocity_enu(ac: Aircraft) -> np.ndarray:
    """ENU velocity in m/s from ground speed, track and vertical rate (unknown parts are 0)."""
    v = np.zeros(3)
    if ac.gs_kt is not None and ac.track_deg is not None:
        v = velocity_enu_m_s(ac.gs_kt, ac.track_deg, 0.0)
    if ac.vr_fpm is not None:
        v[2] = ac.vr_fpm * MPS_PER_FPM
    return v


def _box_distance_m(p: np.ndarray, box: Box) -> float:
    lo, hi = np.asarray(box.min_m), np.asarray(box.max_m)
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))


def safety_box(p0: np.ndarray, v: np.ndarray, t0_s: float, t1_s: float,
               policy: TrafficPolicy) -> Box:
    """The box around p0 swept along v from t0 to t1 seconds after the fix, plus the margins."""
    a, b = p0 + v * t0_s, p0 + v * t1_s
    m = np.array([policy.margin_h_m, policy.margin_h_m, policy.margin_v_m])
    lo, hi = np.minimum(a, b) - m, np.maximum(a, b) + m
    return Box(vec3(lo), vec3(hi - lo))


def clip_box(box: Box, bounds: Box) -> Box | None:
    """The part of box inside bounds, or None when they share no volume."""
    lo = np.maximum(box.min_m, bounds.min_m)
    hi = np.minimum(box.max_m, bounds.max_m)
    if np.any(hi - lo <= 0):
        return None
    return Box(vec3(lo), vec3(hi - lo))


def traffic_obstacles(aircraft: Iterable[Aircraft], origin: Origin, airspace: Airspace,
                      now_s: float, policy: TrafficPolicy,
                      own_icao: int | None = None) -> dict[int, Box]:
    """Sudden obstacles, one per aircraft in or near the airspace, clipped to it; keyed by ICAO."""
    out: dict[int, Box] = {}
    for ac in aircraft:
        if own_icao is not None and ac.icao == own_icao:
            continue
        if not policy.uav_obstacles and ac.category == UAV_CATEGORY:
            continue
        fix_s = ac.last_pos_s if ac.last_pos_s is not None else ac.last_seen_s
        if now_s - fix_s > policy.stale_s:
            continue
        p = aircraft_enu(ac, origin)
        if p is None or _box_distance_m(p, airspace.bounds) > policy.near_m:
            continue
        age = max(0.0, now_s - fix_s)
        box = safety_box(p, aircraft_velocity_enu(ac), 0.0, age + policy.lookahead_s, policy)
        clipped = clip_box(box, airspace.bounds)
        if clipped is not None:
            out[ac.icao] = clipped
    return out


def traffic_positions(aircraft: Iterable[Aircraft], origin: Origin, airspace: Airspace,
                      own_icao: int | None = None) -> dict[int, np.ndarray]:
    """ENU positions of the aircraft whose last fix is inside the airspace, keyed by ICAO."""
    out = {}
    for ac in aircraft:
        if own_icao is not None and ac.icao == own_icao:
            continue
        p = aircraft_enu(ac, origin)
        if p is not None and airspace.contains(p):
            out[ac.icao] = p
    return out


def uav_counts(aircraft: Iterable[Aircraft], origin: Origin, airspace: Airspace,
               broadcast_counts: Mapping[str, int] | Mapping[int, int] | None = None,
               own_icao: int | None = None) -> np.ndarray:
    """AEC_n for SSP: ADS-B positions per cell, raised to the ground station's count where higher.

    The ground station hears the same transponders, so its count and ours overlap: the larger
    of the two is the count, not their sum.
    """
    pos = list(traffic_positions(aircraft, origin, airspace, own_icao).values())
    ours = aec_counts(airspace, np.array(pos) if pos else np.zeros((0, 3)))
    if not broadcast_counts:
        return ours
    return np.maximum(ours, counts_from_mapping(airspace, broadcast_counts))
