"""A simulated multirotor that real ground stations (MAVProxy, MAVSDK, our client) can fly.

MAVLink 2 only (pymavlink's v20 dialect). It speaks as autopilot component 1 of its system:
HEARTBEAT as a quadrotor with ArduCopter (or PX4) modes, the mission protocol server,
COMMAND_LONG/COMMAND_INT with a COMMAND_ACK for every command, SET_MODE, parameters, a
graceful MAVFTP refusal, and telemetry at the usual stream rates. Flight is kinematic and can
run faster than real time (speedup K), so a mission that takes minutes flies in seconds.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from pymavlink.dialects.v20.ardupilotmega import (
    MAV_COLLISION_ACTION_REPORT,
    MAV_COLLISION_SRC_ADSB,
    MAV_COLLISION_THREAT_LEVEL_HIGH,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_UNDEFINED,
    MAV_MISSION_TYPE_MISSION,
)

from mavlink_bridge.geo import Origin
from mavlink_bridge.sim import avoidance
from mavlink_bridge.sim.adsb_in import Traffic, TrafficList
from mavlink_bridge.sim.autopilot import (
    ACTIVE,
    FORCE_MAGIC,
    Autopilot,
    CommandRefused,
    SimState,
)
from mavlink_bridge.sim.mission_server import UPLOAD_TIMING_S, MissionServer, home_mission_item
from mavlink_bridge.sim.mission_store import (
    MissionItem,
    MissionStore,
)
from mavlink_bridge.sim.modes import decode_mode
from mavlink_bridge.sim.params import PARAM_INT8, PARAM_INT16, PARAM_INT32, ParamError, Params
from mavlink_bridge.sim.readiness import DEFAULT_READY_AFTER_S, Boot
from mavlink_bridge.sim.telemetry import DEFAULT_RATES_HZ, NAMES_BY_ID, Telemetry
from mavlink_bridge.sim.transport import Transport, open_transport

if TYPE_CHECKING:
    from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

    from mavlink_bridge.sim.adsb_out import AdsbOut

log = logging.getLogger(__name__)

# ArduPilot SITL's default home (CMAC, Canberra), so logs look familiar to ArduPilot users.
DEFAULT_HOME = (-35.363261, 149.165230, 584.0)

M = mavlink2  # constants
TICK_S = 0.02  # wall-clock step of the simulation loop
AVOID_PERIOD_S = 0.1  # ADS-B avoidance runs at 10 Hz (wall), as ArduCopter schedules it

# MAVFTP requests about a file or directory: refused as "not found" (there is no file system).
_FTP_FILE_OPS = (M.MAV_FTP_OPCODE_LISTDIRECTORY, M.MAV_FTP_OPCODE_OPENFILERO,
                 M.MAV_FTP_OPCODE_READFILE, M.MAV_FTP_OPCODE_REMOVEFILE,
                 M.MAV_FTP_OPCODE_OPENFILEWO, M.MAV_FTP_OPCODE_CALCFILECRC,
                 M.MAV_FTP_OPCODE_BURSTREADFILE)


@dataclass(frozen=True)
class _Stream:
    name: str
    interval_s: float  # 0 disables


class SimVehicle:
    """One simulated vehicle on one listening socket; run it in a thread with start()."""

    def __init__(
        self,
        listen: str = "tcpin:127.0.0.1:5760",
        home_lat_deg: float = DEFAULT_HOME[0],
        home_lon_deg: float = DEFAULT_HOME[1],
        home_alt_m: float = DEFAULT_HOME[2],
        speedup: float = 1.0,
        *,
        system_id: int = 1,
        component_id: int = 1,
        flavor: str = "ardupilot",
        request_kind: str | None = None,
        speed_m_s: float | None = None,
        params: dict[str, float] | None = None,
        answer_missions: bool = True,
        item_timeout_s: float | None = None,
        adsb_out: AdsbOut | None = None,
        rates_hz: dict[str, float] | None = None,
        ready_after_s: float = DEFAULT_READY_AFTER_S,
        tick_s: float = TICK_S,
        avoid_period_s: float = AVOID_PERIOD_S,
    ) -> None:
        if not math.isfinite(speedup) or not 0.01 <= speedup <= 1000:
            raise ValueError(f"speedup={speedup!r}: must be within 0.01..1000")
        if not 1 <= system_id <= 255:
            raise ValueError(f"system_id={system_id}: must be 1..255")
        if not 1 <= component_id <= 255:
            raise ValueError(f"component_id={component_id}: must be 1..255")
        if flavor not in ("ardupilot", "px4"):
            raise ValueError(f"flavor={flavor!r}: must be 'ardupilot' or 'px4'")
        if not (math.isfinite(tick_s) and 0.001 <= tick_s <= 1.0):
            raise ValueError(f"tick_s={tick_s!r}: must be within 0.001..1")
        self.tick_s = float(tick_s)  # wall seconds between simulation steps (TICK_S default)
        if not (math.isfinite(avoid_period_s) and 0.01 <= avoid_period_s <= 5.0):
            raise ValueError(f"avoid_period_s={avoid_period_s!r}: must be within 0.01..5")
        self.avoid_period_s = float(avoid_period_s)  # wall seconds between avoidance updates
        home = Origin(home_lat_deg, home_lon_deg, home_alt_m)  # validates the numbers
        self.listen = listen
        self.system_id = system_id
        self.component_id = component_id
        self.flavor = flavor
        self.speedup = float(speedup)
        overrides = {"SYSID_THISMAV": system_id, "SIM_SPEEDUP": speedup}
        if speed_m_s is not None:
            if not math.isfinite(speed_m_s) or not 0.1 <= speed_m_s <= 20.0:
                raise ValueError(f"speed_m_s={speed_m_s!r}: must be within 0.1..20")
            overrides["WPNAV_SPEED"] = speed_m_s * 100.0
        icao = getattr(adsb_out, "icao", None)
        if icao is not None:
            overrides["ADSB_ICAO_ID"] = icao  # so ADS-B IN drops our own transmissions
        overrides.update(params or {})
        self.params = Params(overrides)
        self.store = MissionStore()
        # Boot readiness (sim seconds): not armable, no GPS fix, no home for ready_after_s
        # after start, as a real autopilot; 0 makes it armable at once (quick demos).
        boot = Boot(flavor, float(ready_after_s))
        self.autopilot = Autopilot(home=home, store=self.store, params=self.params,
                                   flavor=flavor, boot=boot)
        self.adsb_out = adsb_out
        self.received: Counter[str] = Counter()  # message types seen, for tests and logs
        self.commands: Counter[int] = Counter()  # COMMAND_LONG/INT ids seen
        self.adsb_in = TrafficList(self.params)  # ADSB_VEHICLE as ArduPilot's AP_ADSB keeps it
        self.avoidance = avoidance.Avoidance()  # AP_Avoidance over that list (AVD_ENABLE=1)
        self._avoid_at = -math.inf
        self._mav = mavlink2.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self._send_lock = threading.Lock()
        self._transport: Transport = open_transport(listen)
        kind = request_kind or ("legacy" if flavor == "ardupilot" else "int")
        self.missions = MissionServer(
            self.store,
            self._mav,
            self._send,
            home_item=self._home_item if flavor == "ardupilot" else None,
            current_seq=lambda: self.autopilot.current_seq,
            can_clear=lambda: not (
                self.autopilot.armed
                and self.autopilot.mode == "AUTO"
                and self.autopilot.mission_state == ACTIVE
            ),
            on_change=lambda mission_type: self.autopilot.sync_plan(),
            upload_refusal=self._upload_refusal,
            request_kind=kind,
            # The flavor's own re-request and cancel timings unless item_timeout_s is given
            # (then the protocol's: 5 re-requests that far apart, then cancel).
            item_timeout_s=UPLOAD_TIMING_S[flavor][0] if item_timeout_s is None
            else item_timeout_s,
            cancel_after_s=UPLOAD_TIMING_S[flavor][1] if item_timeout_s is None else None,
            answer_uploads=answer_missions,
        )
        self.telemetry = Telemetry(self._mav, flavor, system_id, self._mission_total)
        rates = dict(DEFAULT_RATES_HZ)
        rates.update(rates_hz or {})
        self._streams = {n: _Stream(n, 1.0 / r if r > 0 else 0.0) for n, r in rates.items()}
        self._due: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._state_lock = threading.Lock()
        self._snapshot = self.autopilot.snapshot()
        self._clients_seen = 0
        self._peer: object = None  # the client whose message is being handled

    # ---- public face --------------------------------------------------------------------

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port); port 0 in the listen string picks a free one."""
        return self._transport.address

    @property
    def url(self) -> str:
        """The listen string with the real port."""
        host, port = self.address
        return f"{self._transport.kind}:{host}:{port}"

    @property
    def state(self) -> SimState:
        """Latest state snapshot."""
        with self._state_lock:
            return self._snapshot

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """The mission as held (seq 0 as uploaded; ArduPilot serves home there)."""
        with self._state_lock:
            return self.store.items(MAV_MISSION_TYPE_MISSION)

    @property
    def mode_log(self) -> list[tuple[float, str, bool]]:
        """(sim t_s since boot, mode, by its ADS-B avoidance) of each mode change, the last
        MODE_LOG_MAX."""
        with self._state_lock:
            return list(self.autopilot.mode_log)

    @contextmanager
    def locked(self) -> Iterator[Autopilot]:
        """The autopilot, held still: change it in-process without racing the loop thread."""
        with self._state_lock:
            yield self.autopilot
            self._snapshot = self.autopilot.snapshot()

    @property
    def traffic(self) -> dict[int, Traffic]:
        """ADS-B traffic the autopilot holds (ADSB_TYPE=1, inside ADSB_LIST_RADIUS, < 5 s old)."""
        with self._state_lock:
            return self.adsb_in.current(time.monotonic())

    def start(self) -> SimVehicle:
        """Run the vehicle loop in a daemon thread."""
        if self._thread is not None:
            raise RuntimeError("SimVehicle already started")
        self._thread = threading.Thread(
            target=self.run, name=f"sim-vehicle-{self.url}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the loop and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._transport.close()
        if self.adsb_out is not None and hasattr(self.adsb_out, "close"):
            self.adsb_out.close()  # waits for the encoder to flush its last frames

    def request_stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop.set()

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_until(
        self, predicate: Callable[[SimState], bool], timeout_s: float, poll_s: float = 0.02
    ) -> SimState:
        """Block until predicate(state) holds; raise TimeoutError with the last state if not."""
        deadline = time.monotonic() + timeout_s
        while True:
            s = self.state
            if predicate(s):
                return s
            if time.monotonic() > deadline:
                raise TimeoutError(f"sim vehicle condition not met in {timeout_s:g} s; state {s}")
            time.sleep(poll_s)

    # ---- loop ---------------------------------------------------------------------------

    def run(self) -> None:
        """The vehicle loop: receive, simulate, stream. Returns when stop() is called."""
        last = time.monotonic()
        next_tick = last
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                msgs = self._transport.poll(max(0.0, min(next_tick - now, self.tick_s)))
                for msg in msgs:
                    self._handle(msg)
                if msgs:
                    with self._state_lock:  # `state` shows what the messages changed at once
                        self._snapshot = self.autopilot.snapshot()
                now = time.monotonic()
                if now >= next_tick:
                    dt = min(now - last, 0.5)  # a stalled host must not teleport the vehicle
                    last = now
                    next_tick = now + self.tick_s
                    with self._state_lock:
                        self.autopilot.step(dt * self.speedup)
                        self._avoid(now)
                        self._snapshot = self.autopilot.snapshot()
                        self._drain_events()
                    peers = self._transport.peer_count
                    if peers > self._clients_seen:
                        self._due["HEARTBEAT"] = 0.0  # greet a new ground station at once
                    self._clients_seen = peers
                    self._stream(now)
                    if self.adsb_out is not None:
                        self.adsb_out.feed(self._snapshot)
                self.missions.poll(now)
        except Exception:  # pragma: no cover - logged so a thread death is never silent
            log.exception("sim vehicle loop crashed")
            raise
        finally:
            if self.adsb_out is not None and hasattr(self.adsb_out, "close"):
                self.adsb_out.close()

    # pymavlink's MAVLink object writes through this.
    def write(self, buf: bytes) -> None:
        """Byte sink for the pymavlink encoder (to every client)."""
        self._transport.write(buf)

    def _send(self, msg: MAVLink_message, peer: object = None) -> None:
        """Send to every client, or only to `peer` (a reply to one ground station)."""
        with self._send_lock:
            buf = msg.pack(self._mav)
            self._mav.seq = (self._mav.seq + 1) % 256
            self._transport.write(buf, peer)

    def _reply(self, msg: MAVLink_message) -> None:
        """Answer the ground station whose message is being handled, and no other."""
        self._send(msg, self._peer)

    # ---- streams ------------------------------------------------------------------------

    def _stream(self, now: float) -> None:
        for name, st in self._streams.items():
            if st.interval_s <= 0:
                continue
            due = self._due.get(name, 0.0)
            if now >= due:
                self._due[name] = now + st.interval_s
                self._send_named(name)

    def _send_named(self, name: str, peer: object = None) -> bool:
        msg = self.telemetry.build(name, self.autopilot, self._snapshot)
        if msg is None:
            return False
        self._send(msg, peer)
        return True

    def _mission_total(self) -> int:
        return len(self.missions.served(MAV_MISSION_TYPE_MISSION)) if self.store.items() else 0

    def _upload_refusal(self) -> int | None:
        """ArduPilot answers MISSION_COUNT with an error before its GPS fix; PX4 accepts."""
        ap = self.autopilot
        if self.flavor == "ardupilot" and not ap.boot.has_fix(ap.t_s):
            return M.MAV_MISSION_ERROR
        return None

    def _home_item(self) -> MissionItem:
        h = self.autopilot.home
        return home_mission_item(h.lat_deg, h.lon_deg, h.alt_m)

    def _drain_events(self) -> None:
        ap = self.autopilot
        events, ap.events = ap.events, []
        for ev in events:
            if ev[0] == "current":
                self._send_named("MISSION_CURRENT")
            elif ev[0] == "reached":
                self._send(self._mav.mission_item_reached_encode(ev[1]))
            elif ev[0] == "text":
                self._statustext(ev[1], ev[2])
            elif ev[0] == "home":
                self._send_named("HOME_POSITION")

    def _statustext(self, severity: int, text: str) -> None:
        self._send(self._mav.statustext_encode(severity, text.encode()[:50]))

    # ---- receive ------------------------------------------------------------------------

    def _for_us(self, msg: MAVLink_message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def _handle(self, msg: MAVLink_message) -> None:
        kind = msg.get_type()
        self.received[kind] += 1
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
            return  # our own echo on a shared bus
        if not self._for_us(msg):
            return
        now = time.monotonic()
        self._peer = getattr(msg, "_sim_peer", None)
        with self._state_lock:
            if self.missions.handle(msg, now):
                return
            handler = {
                "COMMAND_LONG": self._on_command_long,
                "COMMAND_INT": self._on_command_int,
                "SET_MODE": self._on_set_mode,
                "MISSION_SET_CURRENT": self._on_mission_set_current,
                "PARAM_REQUEST_LIST": self._on_param_request_list,
                "PARAM_REQUEST_READ": self._on_param_request_read,
                "PARAM_SET": self._on_param_set,
                "FILE_TRANSFER_PROTOCOL": self._on_ftp,
                "REQUEST_DATA_STREAM": self._on_request_data_stream,
                "ADSB_VEHICLE": self._on_adsb_vehicle,
            }.get(kind)
            if handler is not None:
                handler(msg)

    def _ack(self, msg: MAVLink_message, command: int, result: int) -> None:
        self._reply(
            self._mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _on_command_long(self, msg: MAVLink_message) -> None:
        p = [getattr(msg, f"param{i}") for i in range(1, 8)]
        self._command(msg, int(msg.command), p, None)

    def _on_command_int(self, msg: MAVLink_message) -> None:
        m = msg
        p = [m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z]
        self._command(msg, int(m.command), p, int(m.frame))

    def _command(self, msg: MAVLink_message, cmd: int, p: list, frame: int | None) -> None:
        """Run one command and always answer with a COMMAND_ACK."""
        self.commands[cmd] += 1
        ap = self.autopilot
        after: Callable[[], object] | None = None
        raw = list(p)
        # MAVSDK and PX4 send NaN for "unused"; read those as 0 except where NaN means "default".
        p = [float(x) if math.isfinite(x) else 0.0 for x in p]
        try:
            if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
                force = int(round(p[1])) == FORCE_MAGIC
                ap.arm(force) if p[0] >= 0.5 else ap.disarm(force)
            elif cmd == M.MAV_CMD_DO_SET_MODE:
                ap.set_mode(self._mode_from(int(p[0]), p[1], p[2]))
            elif cmd == M.MAV_CMD_NAV_TAKEOFF:
                alt = float(raw[6])
                if not math.isfinite(alt):
                    alt = ap.default_takeoff_alt_m()
                elif self.flavor == "px4":
                    alt -= ap.home.alt_m  # PX4 takes the takeoff altitude above MSL
                ap.takeoff(alt)
            elif cmd == M.MAV_CMD_MISSION_START:
                first, last = int(p[0]), int(p[1])
                if self.flavor == "ardupilot" and (first or last):
                    # ArduCopter: "first-item/last item not supported".
                    raise CommandRefused("MISSION_START: first/last item not supported",
                                         M.MAV_RESULT_DENIED)
                if first > 0:
                    ap.set_current(first)  # PX4 starts from param1
                ap.start_mission()
            elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                ap.set_mode("RTL")
            elif cmd == M.MAV_CMD_NAV_LAND:
                ap.set_mode("LAND")
            elif cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
                ap.set_mode("LOITER")
            elif cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
                ap.set_current(int(p[0]))
            elif cmd == M.MAV_CMD_DO_SET_HOME:
                if p[0] >= 0.5:
                    ap.set_home(*ap.geodetic())
                else:
                    lat, lon = self._latlon(p[4], p[5], frame)
                    ap.set_home(lat, lon, float(p[6]))
            elif cmd == M.MAV_CMD_DO_REPOSITION:
                lat, lon = self._latlon(p[4], p[5], frame)
                ap.reposition(lat, lon, float(p[6]))
            elif cmd == M.MAV_CMD_DO_CHANGE_SPEED:
                ap.change_speed(int(p[0]), float(p[1]))
            elif cmd == M.MAV_CMD_GET_HOME_POSITION:
                if not ap.boot.position_ok(ap.t_s):
                    raise CommandRefused("home not set yet", M.MAV_RESULT_FAILED,
                                         announce=False)
                after = lambda: self._send_named("HOME_POSITION", self._peer)  # noqa: E731
            elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
                name = NAMES_BY_ID.get(int(p[0]))
                if name is None:
                    raise CommandRefused(f"message {int(p[0])} not available", M.MAV_RESULT_FAILED)
                after = lambda: self._send_named(name, self._peer)  # noqa: E731
            elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                after = lambda: self._send_named("AUTOPILOT_VERSION", self._peer)  # noqa: E731
            elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                self._set_interval(int(p[0]), float(p[1]))
            else:
                raise CommandRefused(f"command {cmd} unsupported", M.MAV_RESULT_UNSUPPORTED)
        except CommandRefused as e:
            # The reason goes out before the COMMAND_ACK, as ArduPilot's checks send it.
            self._drain_events()
            if e.result == M.MAV_RESULT_UNSUPPORTED:
                log.debug("%s", e)
            elif e.announce:
                self._statustext(M.MAV_SEVERITY_WARNING, str(e))
            self._ack(msg, cmd, e.result)
        except (ValueError, OverflowError) as e:
            self._statustext(M.MAV_SEVERITY_WARNING, f"command {cmd}: {e}")
            self._ack(msg, cmd, M.MAV_RESULT_DENIED)
        else:
            self._ack(msg, cmd, M.MAV_RESULT_ACCEPTED)
            if after is not None:
                after()
        self._drain_events()

    @staticmethod
    def _latlon(x: float, y: float, frame: int | None) -> tuple[float, float]:
        if frame is None:
            return float(x), float(y)  # COMMAND_LONG carries degrees
        return int(x) * 1e-7, int(y) * 1e-7  # COMMAND_INT carries degE7

    def _mode_from(self, base_mode: int, custom: float, sub: float) -> str:
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise CommandRefused("only custom modes are supported", M.MAV_RESULT_DENIED)
        if self.flavor == "px4":
            name = decode_mode("px4", int(custom), int(sub) if math.isfinite(sub) else 0)
        else:
            name = decode_mode("ardupilot", int(custom))
        if name is None:
            raise CommandRefused(f"unknown custom mode {custom!r}", M.MAV_RESULT_DENIED)
        return name

    def _on_set_mode(self, msg: MAVLink_message) -> None:
        m = msg
        try:
            if self.flavor == "px4":
                name = decode_mode("px4", int(m.custom_mode))
            else:
                name = decode_mode("ardupilot", int(m.custom_mode))
            if name is None or not int(m.base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                raise CommandRefused(f"unknown mode {m.custom_mode}", M.MAV_RESULT_DENIED)
            self.autopilot.set_mode(name)
        except CommandRefused as e:
            # ArduPilot answers SET_MODE with a COMMAND_ACK whose command is the message id.
            self._drain_events()
            self._statustext(M.MAV_SEVERITY_WARNING, str(e))
            self._ack(msg, M.MAVLINK_MSG_ID_SET_MODE, e.result)
        else:
            self._ack(msg, M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)
        self._drain_events()

    def _on_mission_set_current(self, msg: MAVLink_message) -> None:
        try:
            self.autopilot.set_current(int(msg.seq))
        except CommandRefused as e:
            self._statustext(M.MAV_SEVERITY_WARNING, str(e))
        self._drain_events()

    def _set_interval(self, msg_id: int, interval_us: float) -> None:
        name = NAMES_BY_ID.get(msg_id)
        if name is None or name == "AUTOPILOT_VERSION":
            raise CommandRefused(f"message {msg_id} cannot be streamed", M.MAV_RESULT_FAILED)
        if interval_us == 0:
            interval = 1.0 / DEFAULT_RATES_HZ.get(name, 1.0)
        elif interval_us < 0:
            interval = 0.0
        else:
            interval = max(interval_us * 1e-6, self.tick_s)
        self._streams[name] = _Stream(name, interval)
        self._due[name] = 0.0

    def _on_request_data_stream(self, msg: MAVLink_message) -> None:
        rate = int(msg.req_message_rate)
        if not msg.start_stop or rate <= 0:
            return  # keep streaming: other ground stations on this port still listen
        for name in ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE", "VFR_HUD"):
            self._streams[name] = _Stream(name, max(1.0 / rate, self.tick_s))

    # ---- ADS-B IN (what ArduPilot's AP_ADSB does with ADSB_VEHICLE) ---------------------

    def _on_adsb_vehicle(self, msg: MAVLink_message) -> None:
        s = self._snapshot
        self.adsb_in.consider(msg, s.lat_deg, s.lon_deg, time.monotonic(), s.alt_m)

    def _avoid(self, now: float) -> None:
        """AP_Avoidance every avoid_period_s: rate the traffic, take or leave AVOID_ADSB, escape,
        and tell the ground stations (COLLISION) about the most serious threat."""
        p, ap = self.params, self.autopilot
        if (self.flavor != "ardupilot" or int(p.get("AVD_ENABLE")) != 1
                or int(p.get("ADSB_TYPE")) != 1 or now - self._avoid_at < self.avoid_period_s):
            return
        self._avoid_at = now
        if not ap.armed or ap.landed_state in (MAV_LANDED_STATE_UNDEFINED,
                                               MAV_LANDED_STATE_ON_GROUND):
            return  # on the ground (ArduCopter disarms there); taking off and landing it acts
        k = ap.kin
        obstacles = avoidance.obstacles_from_traffic(self.adsb_in.current(now), ap.home, now,
                                                     self.speedup)
        lim = avoidance.Limits.from_params(p)
        d = self.avoidance.update(ap.t_s, ap.mode, ap.home.alt_m + k.u_m,
                                  np.array([k.e_m, k.n_m, k.u_m]),
                                  np.array([k.ve_m_s, k.vn_m_s, k.vz_m_s]), obstacles, lim)
        for mode in (d.recover_to, d.enter_mode):
            if mode is not None:
                self._avoidance_mode(mode)
        if d.escape_dir is not None:
            de, dn, du = (float(x) for x in d.escape_dir)
            ap.escape((de, dn, du), avoidance.ESCAPE_S)
        if d.notify is not None:
            t = d.notify
            action = (lim.fail_action if t.level == MAV_COLLISION_THREAT_LEVEL_HIGH
                      else MAV_COLLISION_ACTION_REPORT)
            self._send(self._mav.collision_encode(
                MAV_COLLISION_SRC_ADSB, t.icao, action, t.level, t.time_to_closest_s,
                t.closest_z_m, t.closest_xy_m))

    def _avoidance_mode(self, mode: str) -> None:
        """Switch for the avoidance, else RTL, else LAND (ArduCopter's
        set_mode_else_try_RTL_else_LAND)."""
        for m in (mode, "RTL", "LAND"):
            try:
                self.autopilot.set_mode(m, by_avoidance=True)
                return
            except CommandRefused:
                continue

    # ---- parameters ---------------------------------------------------------------------

    def _encode_value(self, name: str) -> float:
        value = self.params.get(name)
        ptype = self.params.spec(name).param_type
        if self.flavor == "px4" and ptype in (PARAM_INT8, PARAM_INT16, PARAM_INT32):
            # PX4 sends integer parameters bit-for-bit in the float field.
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return value

    def _decode_value(self, name: str, raw: float) -> float:
        ptype = self.params.spec(name).param_type
        if self.flavor == "px4" and ptype in (PARAM_INT8, PARAM_INT16, PARAM_INT32):
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return raw

    def _param_value(self, name: str) -> object:
        return self._mav.param_value_encode(
            name.encode(),
            self._encode_value(name),
            self.params.spec(name).param_type,
            len(self.params),
            self.params.index(name),
        )

    def _on_param_request_list(self, msg: MAVLink_message) -> None:
        for name in self.params.names():
            self._reply(self._param_value(name))

    @staticmethod
    def _param_id(msg: MAVLink_message) -> str:
        raw = msg.param_id
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "replace")
        return raw.rstrip("\x00")

    def _on_param_request_read(self, msg: MAVLink_message) -> None:
        try:
            index = int(msg.param_index)
            name = self.params.name_at(index) if index >= 0 else self._param_id(msg)
            self._reply(self._param_value(name))
        except ParamError as e:
            log.debug("PARAM_REQUEST_READ: %s", e)  # ArduPilot stays silent too

    def _on_param_set(self, msg: MAVLink_message) -> None:
        name = self._param_id(msg)
        try:
            value = self._decode_value(name, float(msg.param_value))
            self.params.set(name, value)
        except ParamError as e:
            self._statustext(M.MAV_SEVERITY_WARNING, str(e))
            if name not in self.params.names():
                return
        else:
            if name == "SIM_SPEEDUP":
                self.speedup = self.params.get(name)
        # To every client, as ArduPilot does, so other ground stations see the change too.
        self._send(self._param_value(name))  # the value now held, changed or not

    # ---- MAVFTP -------------------------------------------------------------------------

    def _on_ftp(self, msg: MAVLink_message) -> None:
        """Refuse MAVFTP politely: there is no file system, so ground stations fall back."""
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq, session, opcode = struct.unpack_from("<HBB", payload, 0)
        if opcode in (M.MAV_FTP_OPCODE_TERMINATESESSION, M.MAV_FTP_OPCODE_RESETSESSION):
            reply_op, data = M.MAV_FTP_OPCODE_ACK, b""
        elif opcode in _FTP_FILE_OPS:
            reply_op, data = M.MAV_FTP_OPCODE_NAK, bytes([M.MAV_FTP_ERR_FILENOTFOUND])
        elif opcode == M.MAV_FTP_OPCODE_NONE:
            return
        elif opcode >= M.MAV_FTP_OPCODE_ACK:
            return  # an ACK/NAK from a peer's server: not for us
        else:
            reply_op, data = M.MAV_FTP_OPCODE_NAK, bytes([M.MAV_FTP_ERR_UNKNOWNCOMMAND])
        out = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, reply_op, len(data), opcode,
                          0, 0, 0) + data
        out = out.ljust(251, b"\x00")
        self._reply(
            self._mav.file_transfer_protocol_encode(
                0, msg.get_srcSystem(), msg.get_srcComponent(), list(out)
            )
        )

