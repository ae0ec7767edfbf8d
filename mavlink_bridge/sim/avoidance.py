"""ADS-B avoidance of the simulated vehicle: what ArduPilot's AP_Avoidance does with its traffic.

With AVD_ENABLE=1 (and ADSB_TYPE=1, so the traffic list is filled from ADSB_VEHICLE), each
update rates every aircraft of the list by its closest approach over a time horizon, as
AP_Avoidance::update_threat_level does, in local ENU metres:

- HIGH when, within AVD_F_TIME (plus the report's age) seconds, it comes closer than
  AVD_F_DIST_XY horizontally and AVD_F_DIST_Z vertically;
- LOW when it does so within the warning limits (AVD_W_TIME, AVD_W_DIST_XY, AVD_W_DIST_Z);
- NONE otherwise, and for a report over 5 s old.

The horizontal and vertical closest approaches are taken separately over the horizon (a
threat needs both), as ArduPilot does. Where we differ, on purpose and stated: the vertical
one is the true minimum over the horizon (ArduPilot's takes the end of the horizon when the
two close, which misses a crossing); the aircraft's position is carried forward by its
velocity over the report's age; and an escape from a threat moving straight at us (where the
perpendicular ArduPilot flies is undefined and it takes no action) turns right of the
threat's course, so two vehicles meeting head-on part to opposite sides.

On a HIGH threat the action is AVD_F_ACTION (MAV_COLLISION_ACTION): 2 climb or descend away,
3 move horizontally, 4 move perpendicularly in 3-D (each in the AVOID_ADSB mode, 2 s of
escape at the mission speed, renewed while the threat lasts), 5 RTL, 6 hover (LOITER);
0 and 1 only report. The vehicle takes the mode once, when the threat begins: a ground
station that changes mode during it is obeyed. The threat level falls no faster than once
in 2 s (AP_AVOIDANCE_STATE_RECOVERY_TIME_MS); when a HIGH threat has ended, AVD_F_RCVRY says
what follows: 0 stay in AVOID_ADSB (holding), 1 the previous mode, 2 RTL, 3 the previous
mode if it was AUTO, else stay (ArduPilot's description says Loiter; its code holds in
AVOID_ADSB). The most serious threat goes to the ground stations as
COLLISION once a second while there is one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20.ardupilotmega import (
    MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
    MAV_COLLISION_ACTION_HOVER,
    MAV_COLLISION_ACTION_MOVE_HORIZONTALLY,
    MAV_COLLISION_ACTION_MOVE_PERPENDICULAR,
    MAV_COLLISION_ACTION_REPORT,
    MAV_COLLISION_ACTION_RTL,
    MAV_COLLISION_THREAT_LEVEL_HIGH,
    MAV_COLLISION_THREAT_LEVEL_LOW,
    MAV_COLLISION_THREAT_LEVEL_NONE,
)

from mavlink_bridge.adsb_vehicle import STALE_S
from mavlink_bridge.geo import Origin, geodetic_to_enu
from mavlink_bridge.sim.adsb_in import Traffic
from mavlink_bridge.sim.params import Params

STATE_RECOVERY_S = 2.0  # AP_AVOIDANCE_STATE_RECOVERY_TIME_MS: the level falls no faster
ESCAPE_S = 2.0  # AP_AVOIDANCE_ESCAPE_TIME_SEC: an escape runs this long, then is renewed
LOW_SPEED_M_S = 1.0  # a threat slower than this is fled straight away from, not across
NOTIFY_S = 1.0  # COLLISION to the ground stations at most this often
# AVD_F_RCVRY values (AP_Avoidance::RecoveryAction).
RECOVERY_REMAIN, RECOVERY_RESUME, RECOVERY_RTL, RECOVERY_RESUME_IF_AUTO = 0, 1, 2, 3
ESCAPE_ACTIONS = frozenset({MAV_COLLISION_ACTION_ASCEND_OR_DESCEND,
                            MAV_COLLISION_ACTION_MOVE_HORIZONTALLY,
                            MAV_COLLISION_ACTION_MOVE_PERPENDICULAR})


@dataclass(frozen=True)
class Limits:
    """The AVD_* parameters one update reads."""

    fail_action: int
    fail_recovery: int
    obstacles_max: int
    warn_time_s: float
    fail_time_s: float
    warn_xy_m: float
    fail_xy_m: float
    warn_z_m: float
    fail_z_m: float
    fail_alt_min_m: float

    @classmethod
    def from_params(cls, p: Params) -> Limits:
        return cls(fail_action=int(p.get("AVD_F_ACTION")), fail_recovery=int(p.get("AVD_F_RCVRY")),
                   obstacles_max=int(p.get("AVD_OBS_MAX")), warn_time_s=p.get("AVD_W_TIME"),
                   fail_time_s=p.get("AVD_F_TIME"), warn_xy_m=p.get("AVD_W_DIST_XY"),
                   fail_xy_m=p.get("AVD_F_DIST_XY"), warn_z_m=p.get("AVD_W_DIST_Z"),
                   fail_z_m=p.get("AVD_F_DIST_Z"), fail_alt_min_m=p.get("AVD_F_ALT_MIN"))


@dataclass(frozen=True)
class Obstacle:
    """One aircraft of the traffic list, where it is now by its last report (ENU metres)."""

    icao: int
    pos_m: np.ndarray  # (3,) carried forward by the velocity over age_s
    vel_m_s: np.ndarray  # (3,)
    age_s: float


@dataclass(frozen=True)
class Obstacles:
    """The traffic list as arrays, one row per aircraft (what an update rates at once)."""

    icao: np.ndarray  # (N,) int
    pos_m: np.ndarray  # (N, 3) ENU, carried forward by the velocity over age_s
    vel_m_s: np.ndarray  # (N, 3)
    age_s: np.ndarray  # (N,)

    def __len__(self) -> int:
        return len(self.icao)

    @classmethod
    def of(cls, obstacles: list[Obstacle]) -> Obstacles:
        return cls(np.array([o.icao for o in obstacles], int),
                   np.array([o.pos_m for o in obstacles], float).reshape(-1, 3),
                   np.array([o.vel_m_s for o in obstacles], float).reshape(-1, 3),
                   np.array([o.age_s for o in obstacles], float))

    def row(self, i: int) -> Obstacle:
        return Obstacle(int(self.icao[i]), self.pos_m[i], self.vel_m_s[i], float(self.age_s[i]))

    def take(self, idx: np.ndarray) -> Obstacles:
        return Obstacles(self.icao[idx], self.pos_m[idx], self.vel_m_s[idx], self.age_s[idx])


@dataclass(frozen=True)
class Threat:
    """An obstacle rated: its level and its closest approach over the fail horizon."""

    icao: int
    level: int  # MAV_COLLISION_THREAT_LEVEL_*
    closest_xy_m: float
    closest_z_m: float
    time_to_closest_s: float


def closest_approach_m(rel_pos_m: np.ndarray, rel_vel_m_s: np.ndarray, horizon_s: float
                       ) -> tuple[float, float]:
    """(least |rel_pos + rel_vel t| for t in [0, horizon_s], the t where it is least): how
    close an obstacle at rel_pos (from us), closing at rel_vel, comes within the horizon. Works
    on any number of axes (2 for horizontal, 1 for vertical)."""
    d, t = _closest(np.asarray(rel_pos_m, float)[None], np.asarray(rel_vel_m_s, float)[None],
                    np.array([float(horizon_s)]))
    return float(d[0]), float(t[0])


def _closest(p: np.ndarray, v: np.ndarray, horizon_s: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """closest_approach_m for N obstacles at once: p, v (N, axes), horizon_s (N,)."""
    vv = np.einsum("ij,ij->i", v, v)
    pv = np.einsum("ij,ij->i", p, v)
    t = np.where(vv > 1e-12, -pv / np.maximum(vv, 1e-12), 0.0)
    t = np.clip(t, 0.0, np.maximum(horizon_s, 0.0))
    return np.linalg.norm(p + v * t[:, None], axis=1), t


@dataclass(frozen=True)
class Ratings:
    """rate_all's answer: per obstacle, its level and closest approach over the fail horizon."""

    level: np.ndarray  # (N,) MAV_COLLISION_THREAT_LEVEL_*
    closest_xy_m: np.ndarray
    closest_z_m: np.ndarray
    time_to_closest_s: np.ndarray

    def threat(self, icao: int, i: int) -> Threat:
        return Threat(icao, int(self.level[i]), float(self.closest_xy_m[i]),
                      float(self.closest_z_m[i]), float(self.time_to_closest_s[i]))

    def most_serious(self) -> int | None:
        """Index of the highest level, among equals the soonest closest approach; None if
        every level is NONE."""
        live = np.flatnonzero(self.level != MAV_COLLISION_THREAT_LEVEL_NONE)
        if not len(live):
            return None
        return int(live[np.lexsort((self.time_to_closest_s[live], -self.level[live]))[0]])


def rate_all(own_pos_m: np.ndarray, own_vel_m_s: np.ndarray, obs: Obstacles, lim: Limits
             ) -> Ratings:
    """The threat level of every obstacle (AP_Avoidance::update_threat_level, with the changes
    the module docstring gives), all at once."""
    rel_p = obs.pos_m - own_pos_m
    rel_v = obs.vel_m_s - own_vel_m_s

    def near(horizon_s: float, xy_m: float, z_m: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        dxy, t = _closest(rel_p[:, :2], rel_v[:, :2], horizon_s + obs.age_s)
        dz, _ = _closest(rel_p[:, 2:], rel_v[:, 2:], horizon_s + obs.age_s)
        return (dxy < xy_m) & (dz < z_m), dxy, dz, t

    high, dxy, dz, t = near(lim.fail_time_s, lim.fail_xy_m, lim.fail_z_m)
    low = near(lim.warn_time_s, lim.warn_xy_m, lim.warn_z_m)[0]
    level = np.where(high, MAV_COLLISION_THREAT_LEVEL_HIGH,
                     np.where(low, MAV_COLLISION_THREAT_LEVEL_LOW, MAV_COLLISION_THREAT_LEVEL_NONE))
    level[obs.age_s > STALE_S] = MAV_COLLISION_THREAT_LEVEL_NONE
    return Ratings(level, dxy, dz, t)


def rate(own_pos_m: np.ndarray, own_vel_m_s: np.ndarray, ob: Obstacle, lim: Limits) -> Threat:
    """The threat level of one obstacle (rate_all of one)."""
    return rate_all(own_pos_m, own_vel_m_s, Obstacles.of([ob]), lim).threat(ob.icao, 0)


def escape_direction(own_pos_m: np.ndarray, ob: Obstacle, action: int) -> np.ndarray | None:
    """Unit ENU vector to flee an obstacle along, for an escape action, or None.

    Perpendicular (4): away from the obstacle, less the part along its velocity (straight away
    if it is slower than LOW_SPEED_M_S); nearly in line with its course, right of its course.
    Horizontal (3): the same in the horizontal plane. Climb or descend (2): away vertically.
    """
    away = own_pos_m - ob.pos_m
    if action == MAV_COLLISION_ACTION_ASCEND_OR_DESCEND:
        return np.array([0.0, 0.0, 1.0 if away[2] >= 0 else -1.0])
    v = ob.vel_m_s.copy()
    if action == MAV_COLLISION_ACTION_MOVE_HORIZONTALLY:
        away, v = away * np.array([1.0, 1.0, 0.0]), v * np.array([1.0, 1.0, 0.0])
    speed = float(np.linalg.norm(v))
    if speed < LOW_SPEED_M_S:
        d = away
    else:
        d = away - v * (float(away @ v) / (speed * speed))
        if float(np.linalg.norm(d)) < 0.2 * float(np.linalg.norm(away)):
            d = np.array([v[1], -v[0], 0.0])  # in line with its course: right of it
    n = float(np.linalg.norm(d))
    return None if n < 1e-9 else d / n


@dataclass(frozen=True)
class Decision:
    """What one update asks of the autopilot."""

    enter_mode: str | None = None  # switch to this mode now (the threat began)
    escape_dir: np.ndarray | None = None  # in AVOID_ADSB: flee along this unit vector
    recover_to: str | None = None  # the threat ended: switch to this mode
    notify: Threat | None = None  # send COLLISION for this threat now


class Avoidance:
    """The threat level over time and the mode it took (AP_Avoidance::handle_avoidance_local)."""

    def __init__(self) -> None:
        self.level = MAV_COLLISION_THREAT_LEVEL_NONE
        self._changed_s = -math.inf
        self._notified_s = -math.inf
        self.previous_mode: str | None = None  # the mode before the action took over
        self.took_mode: str | None = None  # the mode this threat switched to, if it did
        self.manoeuvres = 0  # HIGH threats that started an action (escape, RTL, hover)

    def update(self, now_s: float, mode: str, alt_amsl_m: float, own_pos_m: np.ndarray,
               own_vel_m_s: np.ndarray, obstacles: Obstacles, lim: Limits) -> Decision:
        # AVD_OBS_MAX: the newest reports are the ones tracked.
        tracked = obstacles
        if len(obstacles) > lim.obstacles_max:
            tracked = obstacles.take(np.argsort(obstacles.age_s, kind="stable")
                                     [:lim.obstacles_max])
        ratings = rate_all(own_pos_m, own_vel_m_s, tracked, lim) if len(tracked) else None
        i = ratings.most_serious() if ratings is not None else None
        worst = None if i is None or ratings is None else ratings.threat(int(tracked.icao[i]), i)
        new = worst.level if worst is not None else MAV_COLLISION_THREAT_LEVEL_NONE
        action = lim.fail_action
        if lim.fail_alt_min_m > 0 and alt_amsl_m < lim.fail_alt_min_m:
            action = min(action, MAV_COLLISION_ACTION_REPORT)
        recover_to = enter = None
        if new != self.level and (new > self.level or now_s - self._changed_s > STATE_RECOVERY_S):
            if self.level == MAV_COLLISION_THREAT_LEVEL_HIGH:
                recover_to = self._recovery(mode, lim.fail_recovery)
            if new == MAV_COLLISION_THREAT_LEVEL_HIGH and action > MAV_COLLISION_ACTION_REPORT:
                enter = self._take(mode, action)
            self.level, self._changed_s = new, now_s
        escape = None
        if (self.level == MAV_COLLISION_THREAT_LEVEL_HIGH and worst is not None
                and self.took_mode == "AVOID_ADSB" and action in ESCAPE_ACTIONS
                and (enter or mode) == "AVOID_ADSB"):
            assert i is not None  # worst is row i
            escape = escape_direction(own_pos_m, tracked.row(i), action)
        notify = None
        if worst is not None and now_s - self._notified_s >= NOTIFY_S:
            notify, self._notified_s = worst, now_s
        return Decision(enter_mode=enter, escape_dir=escape, recover_to=recover_to, notify=notify)

    def _take(self, mode: str, action: int) -> str | None:
        target = {MAV_COLLISION_ACTION_RTL: "RTL", MAV_COLLISION_ACTION_HOVER: "LOITER"}.get(
            action, "AVOID_ADSB")
        if mode == "LAND" or mode == target:
            # ArduCopter takes no action in LAND (nor THROW or FLIP, which the sim does not
            # fly), or when it is already doing it; in RTL it acts, and resumes RTL after.
            return None
        self.previous_mode, self.took_mode = mode, target
        self.manoeuvres += 1
        return target

    def _recovery(self, mode: str, recovery: int) -> str | None:
        took, prev = self.took_mode, self.previous_mode
        self.took_mode, self.previous_mode = None, None
        if took is None or mode != took or recovery == RECOVERY_REMAIN:
            return None  # a ground station changed the mode since: it stays
        if recovery == RECOVERY_RTL:
            return "RTL"
        if recovery == RECOVERY_RESUME_IF_AUTO:
            # Else it holds in AVOID_ADSB: the parameter's description says "else Loiter",
            # but ArduCopter's handle_recovery changes no mode then.
            return "AUTO" if prev == "AUTO" else None
        return prev


def obstacles_from_traffic(traffic: Mapping[int, Traffic], origin: Origin, now_s: float,
                           speedup: float = 1.0) -> Obstacles:
    """The traffic list's aircraft as obstacles in ENU metres from origin (the vehicle's home),
    each carried forward by its velocity over the age of its report (wall seconds since it
    was received, plus its tslc, in sim seconds)."""
    rows = np.array([(t.lat_deg, t.lon_deg, t.altitude_m, t.heading_deg, t.hor_velocity_m_s,
                      t.ver_velocity_m_s, t.received_s) for t in traffic.values()],
                    float).reshape(-1, 7)
    icao = np.fromiter(traffic.keys(), int, len(traffic))
    trk = np.radians(rows[:, 3])
    vel = np.column_stack([rows[:, 4] * np.sin(trk), rows[:, 4] * np.cos(trk), rows[:, 5]])
    age = np.maximum(0.0, now_s - rows[:, 6]) * speedup
    pos = geodetic_to_enu(rows[:, :3], origin) if len(rows) else np.zeros((0, 3))
    return Obstacles(icao, pos + vel * age[:, None], vel, age)
