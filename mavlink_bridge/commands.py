"""Vehicle commands over COMMAND_LONG (arm, mode, mission start), mission progress from
MISSION_CURRENT / MISSION_ITEM_REACHED, and `fly`: upload, arm, start and follow to the end.

A real autopilot refuses to arm (and ArduPilot refuses a mission) for tens of seconds after
boot; `arm_when_ready` and `upload_when_ready` wait and retry with backoff, showing the
vehicle's own reason (mavlink_bridge.readiness). After arming, a step that fails while the
vehicle is still on the ground disarms it (`disarm_on_ground`): nothing of ours leaves a
vehicle armed on the ground.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pymavlink import mavutil
from pymavlink.dialects.v20.ardupilotmega import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_GET_HOME_POSITION,
    MAV_CMD_MISSION_START,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAVLINK_MSG_ID_MISSION_CURRENT,
    MISSION_STATE_COMPLETE,
)

from .link import LinkError, LinkTimeout, MavLink
from .mission import MissionItem
from .mission_client import MissionAckError, MissionClient, TransferStats
from .readiness import Backoff, ReadinessMonitor

if TYPE_CHECKING:
    from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

log = logging.getLogger(__name__)


class CommandError(RuntimeError):
    """A COMMAND_ACK other than ACCEPTED; `result_name` is the MAV_RESULT."""

    def __init__(self, command: str, result: int, result_name: str, detail: str = ""):
        self.command = command
        self.result = result
        self.result_name = result_name
        self.detail = detail
        extra = f" ({detail})" if detail else ""
        super().__init__(f"{command}: vehicle answered COMMAND_ACK {result_name}{extra}")


class CommandTimeout(LinkTimeout):
    """No COMMAND_ACK (or no confirming state) after the retries."""


class NotReadyError(CommandTimeout):
    """The vehicle stayed unarmable (or kept refusing the mission) until the timeout."""


DEFAULT_ARM_TIMEOUT_S = 120.0
PROGRESS_EVERY_S = 5.0
# Refusals that mean "not now": ArduPilot's pre-arm failure, PX4's health checks.
ARM_RETRY_RESULTS = frozenset({mavutil.mavlink.MAV_RESULT_FAILED,
                               mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED})
UPLOAD_RETRY_RESULTS = frozenset({mavutil.mavlink.MAV_MISSION_ERROR,
                                  mavutil.mavlink.MAV_MISSION_DENIED})


def command_long(
    link: MavLink,
    command: int,
    params: Sequence[float] = (),
    *,
    timeout_s: float = 1.5,
    retries: int = 5,
    in_progress_timeout_s: float = 30.0,
) -> None:
    """Send COMMAND_LONG until its COMMAND_ACK; raise CommandError for a refusal.

    Re-sends bump `confirmation`, as the command protocol asks. IN_PROGRESS extends the wait.
    """
    mav = link.mav
    entry = mav.enums["MAV_CMD"].get(command)
    name = entry.name if entry is not None else f"MAV_CMD {command}"
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    ts, tc = link.target_system, link.target_component
    if ts is None:
        raise CommandTimeout(f"{name}: no autopilot known on this link yet")
    texts: list[str] = []
    with link.subscribe(("COMMAND_ACK", "STATUSTEXT")) as sub:
        for confirmation in range(retries + 1):
            link.send(mav.MAVLink_command_long_message(ts, tc, command, confirmation & 0xFF, *p))
            deadline = time.monotonic() + timeout_s
            while (ack := sub.get(deadline - time.monotonic())) is not None:
                if ack.get_type() == "STATUSTEXT":
                    texts.append(str(ack.text))
                    continue
                if int(ack.command) != command:
                    continue
                tsys = getattr(ack, "target_system", 0)
                if tsys not in (0, link.source_system):
                    continue
                result = int(ack.result)
                if result == MAV_RESULT_ACCEPTED:
                    return
                if result == MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + in_progress_timeout_s
                    continue
                rentry = mav.enums["MAV_RESULT"].get(result)
                rname = rentry.name if rentry is not None else f"MAV_RESULT {result}"
                raise CommandError(name, result, rname, "; ".join(texts[-2:]))
    raise CommandTimeout(f"{name}: no COMMAND_ACK from system {ts} after {retries} retries "
                         f"of {timeout_s:g} s")


def auto_mode_name(link: MavLink) -> str:
    """The mode that flies the uploaded mission: AUTO on ArduPilot, MISSION on PX4."""
    return "MISSION" if link.is_px4 else "AUTO"


def hold_mode_name(link: MavLink) -> str:
    """A mode that holds position: LOITER (ArduPilot Copter/Plane, PX4 AUTO.LOITER)."""
    return "LOITER"


def mode_numbers(link: MavLink, mode: str) -> tuple[int, int, int]:
    """(base_mode, custom_mode, custom_sub_mode) for a mode name on this autopilot."""
    mode = mode.upper()
    if link.is_px4:
        if mode not in mavutil.px4_map:
            raise ValueError(f"mode {mode!r}: PX4 modes are {', '.join(sorted(mavutil.px4_map))}")
        base, main, sub = mavutil.px4_map[mode]
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub
    vtype = link.vehicle_type if link.vehicle_type is not None else 2
    mapping = mavutil.mode_mapping_byname(vtype) or mavutil.mode_mapping_byname(2)
    if mode not in mapping:
        raise ValueError(f"mode {mode!r}: ArduPilot modes here are {', '.join(sorted(mapping))}")
    return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mapping[mode]), 0


def current_mode_matches(link: MavLink, custom: int, sub: int) -> bool:
    """True when the target's latest HEARTBEAT shows this custom mode."""
    hb = link.last_heartbeat
    if hb is None:
        return False
    if link.is_px4:
        cm = int(hb.custom_mode)
        return (cm >> 16) & 0xFF == custom and (sub == 0 or (cm >> 24) & 0xFF == sub)
    return int(hb.custom_mode) == custom


def set_mode(link: MavLink, mode: str, *, timeout_s: float = 1.5, retries: int = 5) -> None:
    """MAV_CMD_DO_SET_MODE, then wait for the HEARTBEAT to show the new mode."""
    base, custom, sub = mode_numbers(link, mode)
    command_long(link, MAV_CMD_DO_SET_MODE, (base, custom, sub), timeout_s=timeout_s,
                 retries=retries)
    _wait_heartbeat(link, lambda: current_mode_matches(link, custom, sub),
                    timeout_s * (retries + 1), f"mode {mode}")


def is_armed(link: MavLink) -> bool:
    """True when the target's latest HEARTBEAT has MAV_MODE_FLAG_SAFETY_ARMED."""
    hb = link.last_heartbeat
    return hb is not None and bool(int(hb.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)


def arm(link: MavLink, *, force: bool = False, timeout_s: float = 1.5, retries: int = 5) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM(1), then wait for the armed flag in HEARTBEAT."""
    command_long(link, MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196 if force else 0),
                 timeout_s=timeout_s, retries=retries)
    _wait_heartbeat(link, lambda: is_armed(link), timeout_s * (retries + 1), "armed state")


def disarm(link: MavLink, *, force: bool = False, timeout_s: float = 1.5) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM(0)."""
    command_long(link, MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196 if force else 0),
                 timeout_s=timeout_s)


def _waited(t0: float) -> str:
    return f"{time.monotonic() - t0:.0f} s"


def arm_when_ready(link: MavLink, monitor: ReadinessMonitor, *,
                   timeout_s: float = DEFAULT_ARM_TIMEOUT_S,
                   say: Callable[[str], None] | None = None, retries: int = 5) -> None:
    """Arm as soon as the vehicle lets us: retry refused arms with backoff until timeout_s
    (retries: re-sends of each attempt without an answer).

    An attempt goes when the backoff allows, at once when the telemetry turns ready; each
    refusal makes the autopilot state its reason, which progress lines show (every 5 s).
    """
    say = say or (lambda s: None)
    t0 = time.monotonic()
    bo = Backoff.within(timeout_s)
    was_ready = monitor.state.looks_armable
    last_said = -1e9
    while True:
        monitor.poll(0.0)
        if is_armed(link):
            return
        ready = monitor.state.looks_armable
        if ready and not was_ready:
            bo.next_s = 0.0  # the telemetry just turned ready: try now
        was_ready = ready
        if bo.due():
            try:
                arm(link, retries=retries)
                return
            except CommandError as exc:
                if exc.result not in ARM_RETRY_RESULTS:
                    raise
                monitor.poll(0.3)  # the texts that follow the refusal
                reason = exc.detail or monitor.state.describe()
                if not bo.failed():
                    raise NotReadyError(f"vehicle not armable after {_waited(t0)}: "
                                        f"{reason}") from None
                if time.monotonic() - last_said >= PROGRESS_EVERY_S:
                    last_said = time.monotonic()
                    say(f"not armable yet ({_waited(t0)} of {timeout_s:g} s): {reason}")
        elif time.monotonic() - last_said >= PROGRESS_EVERY_S:
            last_said = time.monotonic()
            say(f"waiting to arm ({_waited(t0)} of {timeout_s:g} s): "
                f"{monitor.state.describe()}")
        monitor.poll(min(0.2, max(0.0, bo.next_s - time.monotonic())))


def upload_when_ready(mc: MissionClient, items: Sequence[MissionItem],
                      monitor: ReadinessMonitor, *, verify: bool = True,
                      timeout_s: float = DEFAULT_ARM_TIMEOUT_S,
                      say: Callable[[str], None] | None = None) -> TransferStats:
    """Upload, retrying with backoff while a vehicle that is not ready yet refuses it.

    ArduPilot answers MISSION_COUNT with an error before its GPS fix; a refusal is retried
    while the telemetry says the vehicle is not ready (or once more), then raised.
    """
    say = say or (lambda s: None)
    t0 = time.monotonic()
    bo = Backoff.within(timeout_s)
    while True:
        try:
            return mc.upload(items, verify=verify)
        except MissionAckError as exc:
            monitor.poll(0.3)
            state = monitor.state
            if exc.result not in UPLOAD_RETRY_RESULTS or (state.looks_armable
                                                          and bo.attempts >= 1):
                raise
            if not bo.failed():
                raise NotReadyError(f"mission refused for {_waited(t0)}: {exc}; "
                                    f"{state.describe()}") from None
            say(f"mission refused ({exc.result_name}), vehicle not ready: {state.describe()}; "
                f"retrying ({_waited(t0)} of {timeout_s:g} s)")
            while not bo.due():
                monitor.poll(max(0.0, min(0.2, bo.next_s - time.monotonic())))


def disarm_on_ground(link: MavLink, monitor: ReadinessMonitor, why: str,
                     say: Callable[[str], None] | None = None) -> bool:
    """After a failed step: disarm a vehicle that is armed and on the ground; True if done."""
    say = say or (lambda s: None)
    monitor.poll(0.0)
    if not is_armed(link) or not monitor.state.on_ground:
        return False
    try:
        disarm(link)
        _wait_heartbeat(link, lambda: not is_armed(link), 5.0, "disarmed state")
    except (CommandError, LinkError) as exc:
        say(f"{why}; DISARM FAILED, the vehicle is armed on the ground: {exc}")
        return False
    say(f"{why}; disarmed (the vehicle was armed on the ground)")
    return True


def restart_mission(link: MavLink, mc: MissionClient) -> int:
    """Point the mission at its first item, as a ground station does before AUTO.

    ArduPilot keeps home at seq 0 and starts at 1; PX4 starts at 0. Without this a vehicle
    whose current item is still the last flight's LAND refuses AUTO ("Auto: Missing Takeoff
    Cmd") or lands at once. Returns the seq set.
    """
    first = 0 if link.is_px4 else 1
    mc.set_current(first)
    return first


def mission_start(link: MavLink, first: int = 0, last: int = 0, *, timeout_s: float = 1.5,
                  retries: int = 5) -> None:
    """MAV_CMD_MISSION_START (first/last 0 = the whole mission from the current item)."""
    command_long(link, MAV_CMD_MISSION_START, (first, last), timeout_s=timeout_s,
                 retries=retries)


def set_message_interval(link: MavLink, msg_id: int, rate_hz: float, *,
                         timeout_s: float = 1.5) -> bool:
    """MAV_CMD_SET_MESSAGE_INTERVAL; False (with a log line) if the vehicle refuses.

    ArduPilot streams MISSION_CURRENT only at the link's SRn_EXT_STAT rate, which is 0 on many
    companion ports; asking for it keeps progress and set_current confirmations flowing.
    """
    interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
    try:
        command_long(link, MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us),
                     timeout_s=timeout_s, retries=2)
    except (CommandError, CommandTimeout) as exc:
        log.info("message %d at %.1f Hz not set: %s", msg_id, rate_hz, exc)
        return False
    return True


def get_home(link: MavLink, *, timeout_s: float = 1.5,
             retries: int = 3) -> tuple[float, float, float] | None:
    """(lat_deg, lon_deg, alt_m AMSL) from HOME_POSITION, asked for with MAV_CMD 410.

    None when the vehicle has no home yet or does not answer.
    """
    with link.subscribe(("HOME_POSITION",)) as sub:
        try:
            command_long(link, MAV_CMD_GET_HOME_POSITION, (), timeout_s=timeout_s,
                         retries=retries)
        except (CommandError, CommandTimeout) as exc:
            log.info("no home position: %s", exc)
        msg = sub.get(timeout_s)
    if msg is None:
        return None
    return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0


def _wait_heartbeat(link: MavLink, ok: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    with link.subscribe(("HEARTBEAT",)) as sub:
        while not ok():
            if sub.get(deadline - time.monotonic()) is None and time.monotonic() >= deadline:
                raise CommandTimeout(f"the vehicle's HEARTBEAT did not show the {what} "
                                     f"within {timeout_s:g} s")


@dataclass
class MissionProgress:
    """Mission progress as MISSION_CURRENT and MISSION_ITEM_REACHED report it."""

    total: int
    current: int | None = None
    reached: set[int] = field(default_factory=set)
    last_reached: int | None = None
    state: int | None = None  # MISSION_STATE from MISSION_CURRENT (MAVLink 2 extension)

    def update(self, msg: MAVLink_message) -> bool:
        """Take one message; return True when something changed."""
        mtype = msg.get_type()
        if mtype == "MISSION_ITEM_REACHED":
            seq = int(msg.seq)
            new = seq not in self.reached
            self.reached.add(seq)
            self.last_reached = seq
            return new
        if mtype == "MISSION_CURRENT":
            changed = int(msg.seq) != self.current
            self.current = int(msg.seq)
            state = getattr(msg, "mission_state", None)
            if state is not None:
                changed |= int(state) != self.state
                self.state = int(state)
            return changed
        return False

    @property
    def complete(self) -> bool:
        """The last item was reached, or MISSION_CURRENT says MISSION_STATE_COMPLETE."""
        return (self.total - 1) in self.reached or self.state == MISSION_STATE_COMPLETE

    def describe(self) -> str:
        """A short progress line."""
        cur = "-" if self.current is None else str(self.current)
        last = "-" if self.last_reached is None else str(self.last_reached)
        return f"current item {cur}/{self.total - 1}, last reached {last}"


def follow(
    link: MavLink,
    total: int,
    *,
    timeout_s: float = 3600.0,
    ends_on_ground: bool = True,
    on_progress: Callable[[MissionProgress], None] | None = None,
    on_tick: Callable[[], None] | None = None,
) -> MissionProgress:
    """Follow the mission until its last item is reached (or the vehicle lands and disarms).

    on_tick runs after every message or second (fly: logs the autopilot's texts in flight)."""
    prog = MissionProgress(total=total)
    deadline = time.monotonic() + timeout_s
    was_armed = is_armed(link)
    types = ("MISSION_CURRENT", "MISSION_ITEM_REACHED", "HEARTBEAT")
    with link.subscribe(types) as sub:
        while not prog.complete:
            left = deadline - time.monotonic()
            if left <= 0:
                raise CommandTimeout(f"mission not finished after {timeout_s:g} s "
                                     f"({prog.describe()})")
            msg = sub.get(min(left, 1.0))
            if on_tick is not None:
                on_tick()
            if msg is None:
                if not link.alive:
                    raise CommandTimeout(f"lost the vehicle's HEARTBEAT ({prog.describe()})")
                continue
            if msg.get_type() == "HEARTBEAT":
                armed = is_armed(link)
                # A mission ending in LAND finishes when the vehicle disarms on the ground.
                if (ends_on_ground and was_armed and not armed and prog.current is not None
                        and prog.current >= total - 1):
                    prog.reached.add(total - 1)
                was_armed = was_armed or armed
                continue
            if prog.update(msg) and on_progress is not None:
                on_progress(prog)
    return prog


def fly(
    link: MavLink,
    items: Sequence[MissionItem],
    *,
    client: MissionClient | None = None,
    verify: bool = True,
    timeout_s: float = 3600.0,
    on_progress: Callable[[MissionProgress], None] | None = None,
    status: Callable[[str], None] | None = None,
    arm_timeout_s: float = DEFAULT_ARM_TIMEOUT_S,
    command_retries: int = 5,
) -> MissionProgress:
    """Upload `items`, arm, switch to the mission mode, start, and follow to the end.

    Waits (up to arm_timeout_s each) for a vehicle that refuses the mission or the arm
    because it is not ready. ArduCopter will not arm in AUTO (ModeAuto::allows_arming), so on
    ArduPilot we arm in GUIDED first and then switch to AUTO, as ground stations do; PX4 arms
    in any mode. The mission is set to its first item before AUTO, so a second flight of the
    same mission starts over. A failure after arming while on the ground disarms.
    command_retries: re-sends of each command (mode, arm, start) without an answer; a
    lossy radio wants more than the default, as `client` wants more for the mission.
    """
    say = status or (lambda s: None)
    mc = client or MissionClient(link)
    with ReadinessMonitor(link) as monitor:
        set_message_interval(link, MAVLINK_MSG_ID_MISSION_CURRENT, 2.0)
        say(f"uploading {len(items)} items")
        upload_when_ready(mc, items, monitor, verify=verify, timeout_s=arm_timeout_s, say=say)
        if not link.is_px4 and not is_armed(link):
            say("mode GUIDED")
            set_mode(link, "GUIDED", retries=command_retries)
        was_armed = is_armed(link)
        try:
            if not was_armed:
                say("arming")
                arm_when_ready(link, monitor, timeout_s=arm_timeout_s, say=say,
                               retries=command_retries)
                say("armed")
            if monitor.state.on_ground:  # in the air, a mission goes on where it is
                restart_mission(link, mc)
            mode = auto_mode_name(link)
            say(f"mode {mode}")
            set_mode(link, mode, retries=command_retries)
            say("mission start")
            mission_start(link, retries=command_retries)
            last = items[-1].command
            return follow(link, len(items), timeout_s=timeout_s,
                          ends_on_ground=last in (MAV_CMD_NAV_LAND,
                                                  MAV_CMD_NAV_RETURN_TO_LAUNCH),
                          on_progress=on_progress, on_tick=lambda: monitor.poll(0.0))
        except BaseException as exc:  # Ctrl-C too: never leave it armed on the ground
            if not was_armed:  # ours to undo (disarm_on_ground does nothing unless armed)
                disarm_on_ground(link, monitor, f"stopped after arming ({exc or 'interrupted'})",
                                 say)
            raise


def replan_in_flight(
    link: MavLink,
    items: Sequence[MissionItem],
    resume_seq: int,
    *,
    client: MissionClient | None = None,
    hold: bool = True,
    verify: bool = True,
) -> None:
    """Replace the mission in flight and continue at `resume_seq`, never flying a stale leg.

    With `hold` (the default) the vehicle first goes to LOITER, so it stops pursuing the old
    leg at once; the new mission is uploaded (and with `verify` read back and compared) while
    it holds (ArduPilot writes uploaded items straight into the live mission, so an unheld
    vehicle could read a mix); MISSION_SET_CURRENT points at `resume_seq`; then AUTO/MISSION
    resumes, flying from where the vehicle is straight to the new item. Without `hold`, the
    vehicle keeps flying its old current item until MISSION_SET_CURRENT lands, i.e. for the
    upload's duration. Without `verify` the hold is about half as long (the read-back is as
    many round trips as the upload); the caller then reads the mission back in flight.
    """
    mc = client or MissionClient(link)
    if not 0 <= resume_seq < len(items):
        raise ValueError(f"resume_seq={resume_seq}: the new mission has {len(items)} items")
    if hold:
        set_mode(link, hold_mode_name(link))
    mc.upload(items, verify=verify)
    mc.set_current(resume_seq)
    if hold:
        set_mode(link, auto_mode_name(link))


class MissionStarter:
    """Arm when the vehicle lets us, then AUTO and start: one short step per call.

    For a loop that must keep running while the vehicle boots (the bridge service): `step()`
    makes at most one attempt when the backoff allows and returns True once the mission is
    started. A refused arm is retried until timeout_s, then NotReadyError. A failure after
    arming while on the ground disarms (and raises).
    """

    def __init__(self, link: MavLink, monitor: ReadinessMonitor, client: MissionClient, *,
                 timeout_s: float = DEFAULT_ARM_TIMEOUT_S,
                 say: Callable[[str], None] | None = None) -> None:
        self.link = link
        self.monitor = monitor
        self.client = client
        self.timeout_s = timeout_s
        self.say = say or (lambda s: None)
        self.backoff = Backoff.within(timeout_s)
        self.reason = ""
        self._t0 = time.monotonic()
        self._said = -1e9

    def step(self) -> bool:
        """One attempt if due; True when the mission has started."""
        link, monitor = self.link, self.monitor
        monitor.poll(0.0)
        if not self.backoff.due():
            return False
        armed_here = False
        if not is_armed(link):
            if not link.is_px4:
                set_mode(link, "GUIDED")
            try:
                arm(link)
            except CommandError as exc:
                if exc.result not in ARM_RETRY_RESULTS:
                    raise
                monitor.poll(0.3)
                self.reason = exc.detail or monitor.state.describe()
                if not self.backoff.failed():
                    raise NotReadyError(f"vehicle not armable after {_waited(self._t0)}: "
                                        f"{self.reason}") from None
                if time.monotonic() - self._said >= PROGRESS_EVERY_S:
                    self._said = time.monotonic()
                    self.say(f"not armable yet ({_waited(self._t0)} of {self.timeout_s:g} s): "
                             f"{self.reason}")
                return False
            armed_here = True
        try:
            if monitor.state.on_ground:  # in the air, a mission goes on where it is
                restart_mission(link, self.client)
            set_mode(link, auto_mode_name(link))
            mission_start(link)
        except BaseException as exc:
            if armed_here or is_armed(link):
                disarm_on_ground(link, monitor, f"mission start failed ({exc})", self.say)
            raise
        return True
