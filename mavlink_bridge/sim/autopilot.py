"""The simulated autopilot: arming, flight modes and mission execution over the kinematics.

No I/O here. The vehicle feeds commands in and drains `events` (mission item reached, current
item changed, status texts) to put on the wire. Two flavours follow the flight stacks that real
ground stations know: "ardupilot" (ArduCopter modes, seq 0 is home, AUTO needs a takeoff item
when armed on the ground) and "px4" (PX4 main/sub modes, no home item, MISSION mode takes off).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20.ardupilotmega import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_DO_SET_HOME,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_SPLINE_WAYPOINT,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
    MAV_LANDED_STATE_UNDEFINED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MISSION_STATE_NO_MISSION,
    MISSION_STATE_NOT_STARTED,
    MISSION_STATE_PAUSED,
)

from mavlink_bridge.geo import GeodeticTrack, Origin, geodetic_to_enu
from mavlink_bridge.sim import kinematics as kin
from mavlink_bridge.sim.kinematics import Limits  # the field `kin` shadows the module in the class
from mavlink_bridge.sim.mission_store import (
    MissionItem,
    MissionStore,
    is_global,
    is_nav,
)
from mavlink_bridge.sim.modes import FLOWN_MODES
from mavlink_bridge.sim.params import Params
from mavlink_bridge.sim.readiness import POSITION_MODES, PREARM_DISPLAY_PERIOD_S, Boot

# Short names for pymavlink's: MAV_LANDED_STATE, MISSION_STATE (MISSION_CURRENT.mission_state)
# and MAV_SEVERITY.
LANDED_UNDEFINED, ON_GROUND, IN_AIR, TAKEOFF, LANDING = (
    MAV_LANDED_STATE_UNDEFINED, MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING)
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = (
    MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE,
    MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE)
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = (
    MAV_SEVERITY_CRITICAL, MAV_SEVERITY_WARNING, MAV_SEVERITY_NOTICE, MAV_SEVERITY_INFO)

FORCE_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that skips checks
SUBSTEP_S = 0.05
MODE_LOG_MAX = 256  # mode changes kept (Autopilot.mode_log): a flight's, never a day's


class CommandRefused(Exception):
    """An autopilot refused a command; `result` is the MAV_RESULT to ack with.

    `announce`: the vehicle sends the text as a WARNING STATUSTEXT (False when the autopilot
    already queued its own texts, as the pre-arm checks do).
    """

    def __init__(self, text: str, result: int = 4, *, announce: bool = True) -> None:
        super().__init__(text)
        self.result = result
        self.announce = announce


@dataclass
class _Leg:
    """What the current NAV item asks for, worked out once when it becomes current."""

    seq: int
    kind: int
    target: tuple[float, float, float]
    radius_m: float = 2.0
    hold_s: float = 0.0
    end_speed_m_s: float = 0.0
    arrived_at_s: float | None = None
    phase: str = "go"


@dataclass(frozen=True)
class SimState:
    """A snapshot of the simulated vehicle, safe to read from another thread."""

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float  # above MSL
    rel_alt_m: float  # above home
    e_m: float
    n_m: float
    u_m: float
    gs_m_s: float
    track_deg: float
    vz_m_s: float
    yaw_deg: float
    armed: bool
    mode: str
    landed_state: int
    mission_state: int
    mission_seq: int
    reached: tuple[int, ...]
    battery_pct: float
    home: tuple[float, float, float]
    position_ok: bool  # EKF has an absolute position; home is set
    armable: bool  # the pre-arm checks pass in the current mode


@dataclass
class Autopilot:
    """Arming, modes and mission execution for one simulated multirotor."""

    home: Origin
    store: MissionStore
    params: Params
    flavor: str = "ardupilot"
    mode: str = ""
    armed: bool = False
    t_s: float = 0.0
    kin: kin.KinState = field(default_factory=kin.KinState)
    events: list[tuple] = field(default_factory=list)
    reached: list[int] = field(default_factory=list)
    mission_state: int = NO_MISSION
    current_seq: int = 0
    flight_time_s: float = 0.0
    boot: Boot = field(default_factory=Boot)
    # (t_s, mode, by_avoidance) of each mode change, the last MODE_LOG_MAX of them
    mode_log: deque[tuple[float, str, bool]] = field(
        default_factory=lambda: deque(maxlen=MODE_LOG_MAX))

    def __post_init__(self) -> None:
        if self.flavor not in ("ardupilot", "px4"):
            raise ValueError(f"flavor={self.flavor!r}: must be 'ardupilot' or 'px4'")
        if not self.mode:
            self.mode = "STABILIZE" if self.flavor == "ardupilot" else "LOITER"
        self._leg: _Leg | None = None
        self._plan_version = -1
        self._speed_override: float | None = None
        self._climb_override: float | None = None
        self._descent_override: float | None = None
        self._jumps: dict[int, int] = {}
        self._hold: tuple[float, float, float] | None = None
        self._geo = GeodeticTrack(self.home)  # snapshots convert every step: anchored
        self._guided: tuple[float, float, float] | None = None
        self._escape: tuple[float, float, float] | None = None  # AVOID_ADSB's target
        self._rtl_phase = ""
        self._landed = True
        self._idle_s = 0.0
        self._prearm_shown_s = -PREARM_DISPLAY_PERIOD_S
        self._reset_pending = False
        self.nav_index_none = False
        if self.boot.flavor != self.flavor:
            self.boot = Boot(self.flavor, self.boot.ready_after_s)
        self.sync_plan()

    # ---- derived values -----------------------------------------------------------------

    @property
    def first_seq(self) -> int:
        """Index of the first flyable item (ArduPilot keeps home at 0)."""
        return 1 if self.flavor == "ardupilot" else 0

    def limits(self) -> Limits:
        """Motion limits from the parameters."""
        p = self.params
        return kin.Limits(
            speed_m_s=p.get("WPNAV_SPEED") / 100.0,
            accel_m_s2=p.get("WPNAV_ACCEL") / 100.0,
            climb_m_s=self._climb_override or p.get("WPNAV_SPEED_UP") / 100.0,
            descent_m_s=self._descent_override or p.get("WPNAV_SPEED_DN") / 100.0,
            land_speed_m_s=p.get("LAND_SPEED") / 100.0,
            turn_rate_deg_s=p.get("ATC_RATE_Y_MAX"),
        )

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE from what the vehicle is doing."""
        if self._landed:
            return ON_GROUND
        if self.kin.vz_m_s > 0.1 and self._taking_off():
            return TAKEOFF
        if self._landing():
            return LANDING
        return IN_AIR

    def _taking_off(self) -> bool:
        leg = self._leg
        if self.mode == "AUTO" and leg is not None:
            return leg.kind == MAV_CMD_NAV_TAKEOFF or leg.phase == "takeoff"
        return self.mode in ("GUIDED", "TAKEOFF") and self._guided is not None

    def _landing(self) -> bool:
        leg = self._leg
        if self.mode == "LAND" or (self.mode == "RTL" and self._rtl_phase == "land"):
            return True
        return self.mode == "AUTO" and leg is not None and leg.phase == "land"

    def geodetic(self) -> tuple[float, float, float]:
        """Current latitude, longitude (deg) and altitude above MSL (m)."""
        if self._geo.origin != self.home:  # a new home: a new frame
            self._geo = GeodeticTrack(self.home)
        return self._geo.to_geodetic(self.kin.e_m, self.kin.n_m, self.kin.u_m)

    def snapshot(self) -> SimState:
        """A frozen copy of the state."""
        lat, lon, alt = self.geodetic()
        k = self.kin
        return SimState(
            t_s=self.t_s,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            rel_alt_m=alt - self.home.alt_m,
            e_m=k.e_m,
            n_m=k.n_m,
            u_m=k.u_m,
            gs_m_s=k.gs_m_s,
            track_deg=k.track_deg,
            vz_m_s=k.vz_m_s,
            yaw_deg=k.yaw_deg % 360.0,
            armed=self.armed,
            mode=self.mode,
            landed_state=self.landed_state,
            mission_state=self.mission_state,
            mission_seq=self.current_seq,
            reached=tuple(self.reached),
            battery_pct=self.battery_pct(),
            home=(self.home.lat_deg, self.home.lon_deg, self.home.alt_m),
            position_ok=self.boot.position_ok(self.t_s),
            armable=self.armable(),
        )

    def armable(self) -> bool:
        """True when an arm command would pass the pre-arm checks now."""
        return not self.boot.failures(self.t_s, self.mode) and self.mode not in ("RTL", "LAND")

    def battery_pct(self) -> float:
        """Remaining battery: a 20-minute hover endurance, linear."""
        return max(0.0, 100.0 - 100.0 * self.flight_time_s / 1200.0)

    def _text(self, severity: int, text: str) -> None:
        self.events.append(("text", severity, text))

    # ---- plan handling ------------------------------------------------------------------

    def _items(self) -> tuple[MissionItem, ...]:
        return self.store.items()

    def _flyable(self) -> bool:
        items = self._items()
        return any(is_nav(it) for it in items[self.first_seq :])

    def sync_plan(self) -> None:
        """Take up a newly uploaded plan: re-target at once, never fly the old segment on."""
        if self.store.version == self._plan_version:
            return
        self._plan_version = self.store.version
        items = self._items()
        self._jumps.clear()
        self._leg = None
        if not self._flyable():
            self.mission_state = NO_MISSION
            self.current_seq = 0
            return
        if self.mission_state in (NO_MISSION, COMPLETE):
            self.mission_state = NOT_STARTED
        if self.mission_state == NOT_STARTED or self.current_seq >= len(items):
            self.current_seq = self.first_seq if self.current_seq >= len(items) else max(
                self.first_seq, self.current_seq
            )
        self.current_seq = max(self.first_seq, min(self.current_seq, len(items) - 1))
        self.events.append(("current", self.current_seq))

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: continue from item `seq`."""
        self.sync_plan()
        items = self._items()
        if self.flavor == "ardupilot" and seq == 0:
            seq = 1  # ArduPilot treats 0 (home) as the start of the mission
        if not items or not 0 <= seq < len(items):
            raise CommandRefused(f"Mission: seq {seq} out of range 0..{len(items) - 1}")
        self.current_seq = seq
        self.nav_index_none = False
        self._leg = None
        if self.mission_state == COMPLETE:
            self.mission_state = ACTIVE if (self.mode == "AUTO" and self.armed) else NOT_STARTED
        self.events.append(("current", seq))

    # ---- commands -----------------------------------------------------------------------

    def arm(self, force: bool = False) -> None:
        """Arm the motors, with the checks ArduCopter/PX4 would make."""
        if self.armed:
            return
        if not force:
            texts = self.boot.refusal_texts(self.t_s, self.mode)
            if texts:
                for text in texts:
                    self._text(SEV_CRITICAL, text)
                self._prearm_shown_s = self.t_s
                raise CommandRefused(texts[0], self.boot.refusal_result(), announce=False)
            if self.mode in ("RTL", "LAND"):
                raise CommandRefused(f"Arm: mode {self.mode} not armable", 4)
            if (
                self.flavor == "ardupilot"
                and self.mode == "AUTO"
                and not int(self.params.get("AUTO_OPTIONS")) & 1
            ):
                raise CommandRefused("Arm: Mode not armable (AUTO_OPTIONS bit 0 unset)", 4)
        if self._reset_pending:
            self._reset_mission()
        self.armed = True
        self._idle_s = 0.0
        self._text(SEV_INFO, "Arming motors")
        self._hold = (self.kin.e_m, self.kin.n_m, self.kin.u_m)
        if self.mode == "AUTO" and self._landed and self._auto_starts_on_entry():
            self._start_mission()

    def disarm(self, force: bool = False) -> None:
        """Disarm; refused in the air unless forced."""
        if not self.armed:
            return
        if not self._landed and not force:
            raise CommandRefused("Disarm: vehicle is flying", 4)
        self._disarm("Disarming motors")
        if not self._landed:
            # Forced disarm in flight: the sim drops it to the ground.
            self.kin = replace(self.kin, u_m=0.0, gs_m_s=0.0, vz_m_s=0.0)
            self._landed = True

    def _disarm(self, text: str) -> None:
        self.armed = False
        self._guided = None
        self._text(SEV_INFO, text)
        if self.mission_state == ACTIVE and self.flavor == "ardupilot":
            self.mission_state = PAUSED if self._leg is not None else self.mission_state
        # ArduCopter's disarm resets the mission (AP_Mission::reset): the next AUTO starts
        # from the first item. Done after this substep, so a LAND that ends the mission still
        # reports its item reached.
        self._reset_pending = self.flavor == "ardupilot"

    def _reset_mission(self) -> None:
        """AP_Mission::reset: no current NAV command (MISSION_CURRENT then shows seq 0, its
        mission state unchanged); the next start flies from the first item."""
        self._reset_pending = False
        self._leg = None
        self._jumps.clear()
        if not self._flyable():
            return
        self.current_seq = self.first_seq
        self.nav_index_none = True
        if self.mission_state in (ACTIVE, PAUSED):
            self.mission_state = NOT_STARTED
        self.events.append(("current", self.current_seq))

    @property
    def reported_seq(self) -> int:
        """MISSION_CURRENT.seq: 0 after a reset (ArduPilot: no NAV command loaded)."""
        return 0 if self.nav_index_none else self.current_seq

    def _auto_starts_on_entry(self) -> bool:
        if self.flavor == "px4":
            return True
        # No RC throttle in the sim: AUTO_OPTIONS bit 1 is ArduCopter's "take off without
        # raising the throttle"; otherwise MAV_CMD_MISSION_START starts the mission.
        return bool(int(self.params.get("AUTO_OPTIONS")) & 2)

    def set_mode(self, mode: str, *, by_avoidance: bool = False) -> None:
        """Change flight mode, refusing what the flight stack would refuse. AVOID_ADSB is
        entered only by the vehicle's ADS-B avoidance (`by_avoidance`)."""
        avoid = mode == "AVOID_ADSB" and by_avoidance and self.flavor == "ardupilot"
        if (mode not in FLOWN_MODES and not avoid) or (mode == "TAKEOFF" and self.flavor != "px4"):
            raise CommandRefused(f"Mode {mode} not supported by the sim", 3)
        if mode == self.mode:
            return
        self.sync_plan()
        if mode == "AUTO":
            if not self._flyable():
                raise CommandRefused("Mode change failed: no mission", 4)
            if (
                self.flavor == "ardupilot"
                and self.armed
                and self._landed
                and not self._starts_with_takeoff()
            ):
                raise CommandRefused("Auto: Missing Takeoff Cmd", 4)
        if (self.armed and mode in POSITION_MODES and self.flavor == "ardupilot"
                and not self.boot.position_ok(self.t_s)):
            # ArduCopter checks a mode's needs only when armed (disarmed, arming decides).
            raise CommandRefused(f"Mode change to {mode} failed: requires position", 4)
        previous = self.mode
        self.mode = mode
        self.mode_log.append((self.t_s, mode, by_avoidance))
        self._hold = (self.kin.e_m, self.kin.n_m, self.kin.u_m)
        self._rtl_phase = ""
        if previous == "AUTO" and self.mission_state == ACTIVE:
            self.mission_state = PAUSED
        if mode == "AUTO":
            if self.armed and (not self._landed or self._auto_starts_on_entry()):
                self._start_mission()
        elif mode == "TAKEOFF":
            self._guided = (self.kin.e_m, self.kin.n_m, self.default_takeoff_alt_m())
        elif mode != "GUIDED":
            self._guided = None
        self._escape = None
        self._text(SEV_INFO, f"Mode {mode}")

    def _starts_with_takeoff(self) -> bool:
        for it in self._items()[self.current_seq if self.current_seq >= self.first_seq else 1 :]:
            if is_nav(it):
                return it.command == MAV_CMD_NAV_TAKEOFF
        return False

    def start_mission(self) -> None:
        """MAV_CMD_MISSION_START: AUTO, then fly from the current (or first) item."""
        if self.mode != "AUTO":
            self.set_mode("AUTO")
        if self.armed:
            if self._landed and self.flavor == "ardupilot" and not self._starts_with_takeoff():
                raise CommandRefused("Auto: Missing Takeoff Cmd", 4)
            self._start_mission()

    def _start_mission(self) -> None:
        self.sync_plan()
        if not self._flyable():
            return
        if self.mission_state in (COMPLETE, NOT_STARTED) and self._landed:
            self.current_seq = self.first_seq
            self.reached.clear()
            self._jumps.clear()
            self._leg = None
        elif self.mission_state == COMPLETE:
            self.current_seq = self.first_seq
            self._leg = None
        self.mission_state = ACTIVE
        self.nav_index_none = False
        self.events.append(("current", self.current_seq))
        self._text(SEV_INFO, f"Mission: {self.current_seq} started")

    def escape(self, direction: tuple[float, float, float], duration_s: float) -> None:
        """In AVOID_ADSB: fly along a unit ENU direction for duration_s at the mission speed
        (horizontally) and the climb or descent rate (vertically); renewed by each call."""
        if self.mode != "AVOID_ADSB":
            return
        lim = replace(self.limits(), speed_m_s=self._cruise())
        de, dn, du = direction
        vz = lim.climb_m_s if du > 0 else lim.descent_m_s
        self._escape = (self.kin.e_m + de * lim.speed_m_s * duration_s,
                        self.kin.n_m + dn * lim.speed_m_s * duration_s,
                        max(0.5, self.kin.u_m + du * vz * duration_s))

    def change_speed(self, speed_type: int, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: 0/1 horizontal (airspeed read as ground speed), 2 climb, 3 descent."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise CommandRefused(f"speed {speed_m_s!r} m/s: must be positive", 2)
        if speed_m_s > 50:
            raise CommandRefused(f"speed {speed_m_s:g} m/s: above 50", 4)
        if speed_type in (0, 1):
            self._speed_override = float(speed_m_s)
        elif speed_type == 2:
            self._climb_override = float(speed_m_s)
        elif speed_type == 3:
            self._descent_override = float(speed_m_s)
        else:
            raise CommandRefused(f"speed type {speed_type} unknown", 2)

    def default_takeoff_alt_m(self) -> float:
        """Takeoff height when none is given (PILOT_TKOFF_ALT, at least PX4's 2.5 m)."""
        return max(2.5, self.params.get("PILOT_TKOFF_ALT") / 100.0)

    def takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF as a command: GUIDED (ArduPilot) or TAKEOFF (PX4), armed."""
        if not math.isfinite(alt_m) or not 0.5 <= alt_m <= 5000:
            raise CommandRefused(f"Takeoff: altitude {alt_m!r} m out of range", 2)
        if not self.armed:
            raise CommandRefused("Takeoff: not armed", 1)
        if self.flavor == "ardupilot" and self.mode != "GUIDED":
            raise CommandRefused("Takeoff: only in GUIDED", 4)
        if not self._landed:
            raise CommandRefused("Takeoff: already flying", 4)
        if self.flavor == "px4" and self.mode != "TAKEOFF":
            self.set_mode("TAKEOFF")
        self._guided = (self.kin.e_m, self.kin.n_m, alt_m)

    def reposition(self, lat_deg: float, lon_deg: float, rel_alt_m: float) -> None:
        """MAV_CMD_DO_REPOSITION: fly to a point and hold there (GUIDED)."""
        if self._landed:
            raise CommandRefused("Reposition: on the ground", 4)
        target = self._enu_of(lat_deg, lon_deg, rel_alt_m, relative=True)
        if self.mode != "GUIDED":
            self.set_mode("GUIDED")
        self._guided = target

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """Move home, keeping the vehicle where it is on the globe."""
        lat, lon, alt = self.geodetic()
        new_home = Origin(lat_deg, lon_deg, alt_m)
        e, n, u = geodetic_to_enu([[lat, lon, alt]], new_home)[0]
        self.home = new_home
        self.kin = replace(self.kin, e_m=float(e), n_m=float(n), u_m=float(u))
        self._leg = None
        self.events.append(("home",))

    # ---- the clock ----------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance simulated time by `dt_s` seconds, in fixed substeps."""
        self.sync_plan()
        t0 = self.t_s
        n = max(1, int(math.ceil(dt_s / SUBSTEP_S)))
        h = dt_s / n
        for _ in range(n):
            self._substep(h)
        self._boot_texts(t0)

    def _boot_texts(self, t0_s: float) -> None:
        """Boot milestones, and the failing pre-arm checks every 30 s while disarmed."""
        for text in self.boot.milestones(t0_s, self.t_s):
            self._text(SEV_INFO, text)
        if t0_s < self.boot.ready_after_s <= self.t_s:
            self.events.append(("home",))  # home is set once the EKF has a position
        if self.armed or self.t_s - self._prearm_shown_s < PREARM_DISPLAY_PERIOD_S:
            return
        texts = self.boot.prearm_texts(self.t_s, self.mode)
        if texts:
            self._prearm_shown_s = self.t_s
            for text in texts:
                self._text(SEV_CRITICAL, text)

    def _substep(self, dt: float) -> None:
        self.t_s += dt
        if self._reset_pending and not self.armed:
            self._reset_mission()
        if self.armed:
            self.flight_time_s += dt
        lim = self.limits()
        if not self.armed:
            self.kin = replace(self.kin, gs_m_s=0.0, vz_m_s=0.0, turn_rate_deg_s=0.0)
            return
        if self.mode == "AUTO":
            self._auto(dt, lim)
        elif self.mode in ("GUIDED", "TAKEOFF"):
            self._guided_step(dt, lim)
        elif self.mode == "RTL":
            self._rtl(dt, lim)
        elif self.mode == "LAND":
            self._land_here(dt, lim)
        elif self.mode == "AVOID_ADSB" and self._escape is not None:
            self.kin = kin.step_toward(self.kin, self._escape, lim, dt)
        else:
            self._hover(dt, lim)
        self._after_motion()
        self._auto_disarm(dt)

    def _after_motion(self) -> None:
        if self.kin.u_m > 0.3:
            self._landed = False

    def _auto_disarm(self, dt: float) -> None:
        """ArduCopter's DISARM_DELAY: armed on the ground and not taking off -> disarm."""
        delay = self.params.get("DISARM_DELAY")
        idle = self.armed and self._landed and self.kin.vz_m_s <= 0.0
        self._idle_s = self._idle_s + dt if idle else 0.0
        if delay > 0 and self._idle_s >= delay:
            self._disarm("Disarming: DISARM_DELAY on the ground")
            self._idle_s = 0.0

    def _hover(self, dt: float, lim: Limits) -> None:
        if self._landed:
            return
        hold = self._hold or (self.kin.e_m, self.kin.n_m, self.kin.u_m)
        if self.kin.gs_m_s > 0.05:
            self.kin = kin.brake(self.kin, lim, dt)
            self._hold = (self.kin.e_m, self.kin.n_m, hold[2])
        else:
            self.kin = kin.step_toward(self.kin, hold, lim, dt)

    def _guided_step(self, dt: float, lim: Limits) -> None:
        if self._guided is None:
            self._hover(dt, lim)
            return
        self.kin = kin.step_toward(self.kin, self._guided, lim, dt)
        if self.flavor == "px4" and self.mode == "TAKEOFF" and self._at(self._guided, 0.5, 0.3):
            self.mode = "LOITER"  # PX4 holds after a takeoff
            self._hold = self._guided
            self._guided = None

    def _touchdown(self) -> bool:
        """Ground contact: land, stop, disarm as ArduCopter/PX4 do after landing."""
        if self.kin.u_m > 0.0:
            return False
        self.kin = replace(self.kin, u_m=0.0, vz_m_s=0.0, gs_m_s=0.0)
        self._landed = True
        self._disarm("Land complete, disarming")
        return True

    def _descend(self, dt: float, lim: Limits) -> None:
        low = self.params.get("LAND_ALT_LOW") / 100.0
        rate = lim.descent_m_s if self.kin.u_m > low else lim.land_speed_m_s
        s = kin.brake(self.kin, lim, dt) if self.kin.gs_m_s > 0.05 else self.kin
        self.kin = kin.step_vertical(s, -1.0, lim, dt, descent_m_s=rate)

    def _land_here(self, dt: float, lim: Limits) -> None:
        if self._landed:
            return
        self._descend(dt, lim)
        self._touchdown()

    def _rtl(self, dt: float, lim: Limits) -> None:
        if self._landed:
            return
        rtl_alt = self.params.get("RTL_ALT") / 100.0
        if not self._rtl_phase:
            self._rtl_phase = "climb" if self.kin.u_m < rtl_alt - 0.5 else "return"
            self._rtl_alt = max(self.kin.u_m, rtl_alt)
        if self._rtl_phase == "climb":
            s = kin.brake(self.kin, lim, dt)
            self.kin = kin.step_vertical(s, self._rtl_alt, lim, dt)
            if abs(self.kin.u_m - self._rtl_alt) < 0.3:
                self._rtl_phase = "return"
        elif self._rtl_phase == "return":
            self.kin = kin.step_toward(self.kin, (0.0, 0.0, self._rtl_alt), lim, dt)
            if self._at((0.0, 0.0, self._rtl_alt), 1.0, 0.5) and self.kin.gs_m_s < 0.2:
                self._rtl_phase = "land"
        else:
            self._descend(dt, lim)
            if self._touchdown():
                self._rtl_phase = ""

    def _at(self, target: tuple[float, float, float], radius_m: float, dz_m: float) -> bool:
        return (
            kin.horizontal_distance_m(self.kin, target[0], target[1]) <= radius_m
            and abs(self.kin.u_m - target[2]) <= dz_m
        )

    # ---- AUTO ---------------------------------------------------------------------------

    def _enu_of(
        self, lat_deg: float, lon_deg: float, z_m: float, relative: bool
    ) -> tuple[float, float, float]:
        """ENU of a mission point; 0/0 means "here", as ArduPilot reads it."""
        if lat_deg == 0.0 and lon_deg == 0.0:
            e, n = self.kin.e_m, self.kin.n_m
            u = z_m if relative else z_m - self.home.alt_m
            return e, n, u
        amsl = self.home.alt_m + z_m if relative else z_m
        e, n, u = geodetic_to_enu([[lat_deg, lon_deg, amsl]], self.home)[0]
        return float(e), float(n), float(u)

    def _item_target(self, it: MissionItem) -> tuple[float, float, float]:
        relative = it.frame not in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
        if not is_global(it):
            # MAV_FRAME_MISSION etc.: no position, stay where we are at z.
            return self.kin.e_m, self.kin.n_m, it.z if it.z > 0 else self.kin.u_m
        return self._enu_of(it.lat_deg, it.lon_deg, it.z, relative)

    def _next_nav(self, seq: int) -> MissionItem | None:
        for it in self._items()[seq + 1 :]:
            if is_nav(it):
                return it
        return None

    def _make_leg(self, it: MissionItem) -> _Leg:
        lim_radius = self.params.get("WPNAV_RADIUS") / 100.0
        kind = it.command
        if kind == MAV_CMD_NAV_TAKEOFF:
            alt = it.z if it.z > 0 else max(1.0, self.params.get("PILOT_TKOFF_ALT") / 100.0)
            if it.frame in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT):
                alt = it.z - self.home.alt_m
            return _Leg(it.seq, kind, (self.kin.e_m, self.kin.n_m, max(alt, 1.0)))
        if kind == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return _Leg(it.seq, kind, (0.0, 0.0, 0.0))
        if kind == MAV_CMD_NAV_DELAY:
            return _Leg(it.seq, kind, (self.kin.e_m, self.kin.n_m, self.kin.u_m), hold_s=it.param1)
        target = self._item_target(it)
        if kind == MAV_CMD_NAV_LAND:
            if is_global(it) and (it.x != 0 or it.y != 0):
                return _Leg(it.seq, kind, (target[0], target[1], self.kin.u_m), phase="go")
            return _Leg(it.seq, kind, (self.kin.e_m, self.kin.n_m, 0.0), phase="land")
        target = (target[0], target[1], max(0.5, target[2]))
        radius = lim_radius
        hold = 0.0
        if kind in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_SPLINE_WAYPOINT):
            hold = max(0.0, it.param1) if math.isfinite(it.param1) else 0.0
            if math.isfinite(it.param2) and it.param2 > 0:
                radius = it.param2
        elif kind == MAV_CMD_NAV_LOITER_TIME:
            hold = max(0.0, it.param1)
        elif kind == MAV_CMD_NAV_LOITER_TURNS:
            r = abs(it.param3) if math.isfinite(it.param3) and it.param3 != 0 else 10.0
            hold = max(0.0, it.param1) * 2 * math.pi * r / self.limits().speed_m_s
        leg = _Leg(it.seq, kind, target, radius_m=max(0.2, radius), hold_s=hold)
        nxt = self._next_nav(it.seq)
        passing = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_SPLINE_WAYPOINT)
        if kind in passing and hold == 0 and nxt is not None:
            if nxt.command in passing and is_global(nxt):
                # Pass-through: carry speed into the corner in proportion to how gentle it is.
                nt = self._item_target(nxt)
                a_in = kin.bearing_deg(target[0] - self.kin.e_m, target[1] - self.kin.n_m)
                a_out = kin.bearing_deg(nt[0] - target[0], nt[1] - target[1])
                turn = abs(kin.wrap180(a_out - a_in))
                leg.end_speed_m_s = self._cruise() * max(0.0, math.cos(math.radians(turn)))
        if self._landed and self.flavor == "px4":
            leg.phase = "takeoff"  # PX4 climbs first when a mission starts on the ground
        return leg

    def _cruise(self) -> float:
        return self._speed_override or self.limits().speed_m_s

    def _advance(self) -> None:
        items = self._items()
        self._leg = None
        if self.current_seq + 1 >= len(items):
            self.mission_state = COMPLETE
            self._hold = (self.kin.e_m, self.kin.n_m, self.kin.u_m)
            self._text(SEV_INFO, "Mission complete")
            if self.flavor == "px4" and not self._landed:
                self.mode = "LOITER"
            return
        self.current_seq += 1
        self.events.append(("current", self.current_seq))

    def _reached(self, seq: int) -> None:
        self.reached.append(seq)
        self.events.append(("reached", seq))
        self._text(SEV_INFO, f"Reached command #{seq}")

    def _run_do_items(self) -> bool:
        """Execute DO items at the pointer; return False when the mission ended."""
        items = self._items()
        for _ in range(len(items) + 1):
            if self.mission_state != ACTIVE or self.current_seq >= len(items):
                return False
            it = items[self.current_seq]
            if is_nav(it):
                return True
            if it.command == MAV_CMD_DO_CHANGE_SPEED and math.isfinite(it.param2) and it.param2 > 0:
                try:
                    self.change_speed(int(it.param1) if math.isfinite(it.param1) else 1, it.param2)
                except CommandRefused as e:
                    self._text(SEV_WARNING, str(e))
            elif it.command == MAV_CMD_DO_SET_HOME:
                if it.param1 == 1 or not is_global(it):
                    self.set_home(*self.geodetic())
                else:
                    self.set_home(it.lat_deg, it.lon_deg, it.z)
            elif it.command == MAV_CMD_DO_JUMP:
                target = int(it.param1)
                left = self._jumps.setdefault(it.seq, int(it.param2))
                if (left > 0 or left < 0) and 0 <= target < len(items):
                    if left > 0:
                        self._jumps[it.seq] = left - 1
                    self.current_seq = max(self.first_seq, target)
                    self.events.append(("current", self.current_seq))
                    continue
            self._advance()
        return False

    def _auto(self, dt: float, lim: Limits) -> None:
        if self.mission_state != ACTIVE:
            self._hover(dt, lim)
            return
        if not self._run_do_items():
            self._hover(dt, lim)
            return
        it = self._items()[self.current_seq]
        if self._leg is None or self._leg.seq != it.seq:
            self._leg = self._make_leg(it)
        leg = self._leg
        lim = replace(lim, speed_m_s=self._cruise())
        kind = leg.kind
        done = False
        if kind == MAV_CMD_NAV_TAKEOFF:
            s = kin.brake(self.kin, lim, dt) if self.kin.gs_m_s > 0.05 else self.kin
            self.kin = kin.step_vertical(s, leg.target[2], lim, dt)
            done = abs(self.kin.u_m - leg.target[2]) < 0.1
        elif kind == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._rtl(dt, lim)
            done = self._landed
        elif kind == MAV_CMD_NAV_LAND:
            if leg.phase == "go":
                self.kin = kin.step_toward(self.kin, leg.target, lim, dt)
                if self._at(leg.target, 1.0, 1.0) and self.kin.gs_m_s < 0.2:
                    leg.phase = "land"
            else:
                self._descend(dt, lim)
                done = self._touchdown()
        elif kind in (MAV_CMD_NAV_DELAY,) or not self._positional(kind):
            self._hover(dt, lim)
            if kind != MAV_CMD_NAV_DELAY:
                done = True  # a NAV command we do not fly: skip it, as ArduPilot does
            else:
                leg.arrived_at_s = self.t_s if leg.arrived_at_s is None else leg.arrived_at_s
                done = self.t_s - leg.arrived_at_s >= leg.hold_s
        else:
            done = self._fly_to(leg, dt, lim)
        if done:
            self._reached(leg.seq)
            self._advance()

    @staticmethod
    def _positional(kind: int) -> bool:
        return kind in (
            MAV_CMD_NAV_WAYPOINT,
            MAV_CMD_NAV_SPLINE_WAYPOINT,
            MAV_CMD_NAV_LOITER_TIME,
            MAV_CMD_NAV_LOITER_TURNS,
            MAV_CMD_NAV_LOITER_UNLIM,
        )

    def _fly_to(self, leg: _Leg, dt: float, lim: Limits) -> bool:
        if leg.phase == "takeoff":
            self.kin = kin.step_vertical(self.kin, leg.target[2], lim, dt)
            if abs(self.kin.u_m - leg.target[2]) < 0.3:
                leg.phase = "go"
            return False
        if leg.arrived_at_s is None:
            self.kin = kin.step_toward(
                self.kin, leg.target, lim, dt, end_speed_m_s=leg.end_speed_m_s
            )
            if self._at(leg.target, leg.radius_m, 1.0):
                leg.arrived_at_s = self.t_s
            else:
                return False
        else:
            self.kin = kin.step_toward(self.kin, leg.target, lim, dt)
        if leg.kind == MAV_CMD_NAV_LOITER_UNLIM:
            return False
        return self.t_s - leg.arrived_at_s >= leg.hold_s
