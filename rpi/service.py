"""The bridge service: ADS-B IN -> traffic table -> planner view -> route -> mission, with
ADS-B OUT from telemetry, ADSB_VEHICLE forwarding and the standard network outputs.

One loop in the calling thread decides; the I/O edges (radio, network outputs, MAVLink,
ADS-B OUT sink, broadcast socket) each run in their own thread or socket. Uploads happen in the
loop, so SIGTERM (which only sets a flag) never cuts one in half.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
from pymavlink.dialects.v20.ardupilotmega import (
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MAVLink_message,
)

from adsb.decode.track import TrafficTable
from adsb.encode.schedule import ScheduledFrame
from adsb.net.http import HttpServer
from adsb.net.server import OutputServers
from adsb.types import Aircraft
from mavlink_bridge.adsb_vehicle import AdsbForwarder
from mavlink_bridge.commands import (
    CommandTimeout,
    MissionStarter,
    NotReadyError,
    replan_in_flight,
)
from mavlink_bridge.geo import Origin, geodetic_to_enu
from mavlink_bridge.link import LinkError, MavLink
from mavlink_bridge.mission_client import MissionClient
from mavlink_bridge.readiness import Backoff, ReadinessMonitor
from planner.airspace import Airspace
from planner.collision import path_is_clear
from planner.geometry import Box
from planner.params import PlannerParams
from rpi.adsb_in import AdsbIn, AdsbInError
from rpi.broadcast import BroadcastReceiver, RelayedPicture, parse_listen
from rpi.buildings import BuildingsError, load_obstacles
from rpi.config import BridgeConfig, ConfigError
from rpi.flight import (
    MissionLayout,
    PlanError,
    ReplanInfo,
    Route,
    avoid,
    mission_differences,
    plan_initial,
    route_conflicts,
    route_mission,
    window_reroute,
)
from rpi.ownship import OwnshipOut, ownstate_from_global_position
from rpi.ports import busy_ports, check_ports
from rpi.preflight import path_problems, planner_problem
from rpi.progress import FlightProgress, PendingUpdate, ReplanMemory
from rpi.status import Health, StatusLine
from rpi.view import traffic_obstacles, uav_counts
from rpi.web.layers import airspace_layer
from rpi.web.live import LiveMap

log = logging.getLogger("adsb_bridge.service")
TICK_S = 0.05
TELEMETRY = ("GLOBAL_POSITION_INT", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "HEARTBEAT")


class ServiceError(RuntimeError):
    """The service cannot start: no dongle, a port in use, a bad connection string."""


@dataclass
class Record:
    """What the service did, for the demo's report and for tests."""

    frames: int = 0
    aircraft_seen: set[int] = field(default_factory=set)
    initial_route: Route | None = None
    route: Route | None = None
    replans: list[ReplanInfo] = field(default_factory=list)
    missions_uploaded: int = 0
    # t, e, n, u; bounded so a service that runs for days keeps flat memory (~3 h at 10 Hz).
    track_m: deque[tuple[float, float, float, float]] = field(
        default_factory=lambda: deque(maxlen=100_000))
    traffic_boxes: dict[str, Box] = field(default_factory=dict)  # as used by the first plan
    broadcast_boxes: dict[str, Box] = field(default_factory=dict)
    goal_reached: bool = False
    started_s: float | None = None  # wall clock of the mission start
    goal_s: float | None = None
    plan_time_s: float = 0.0
    link_drops: int = 0
    outputs_published: int = 0  # frames sent out on the AVR/Beast/SBS/JSON outputs
    # (start, seconds) of each in-flight update by the service's clock: the vehicle holds
    # for that long; bounded as track_m is
    updates_s: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=10_000))
    events: deque[str] = field(default_factory=lambda: deque(maxlen=1000))


def load_static(cfg: BridgeConfig) -> list[Box]:
    """The configured buildings as ENU boxes; a bad file is a ConfigError naming it."""
    if cfg.obstacles.file is None:
        return []
    a = cfg.airspace
    try:
        return load_obstacles(cfg.obstacles.file, a.origin_lat_deg, a.origin_lon_deg,
                              a.origin_alt_m, cfg.obstacles.default_height_m)
    except BuildingsError as e:
        raise ConfigError([f"obstacles.file: {e}"]) from None


def make_airspace(cfg: BridgeConfig, static: list[Box]) -> Airspace:
    """The planner's airspace, with the buildings that reach into it."""
    bounds = Box((0.0, 0.0, 0.0), cfg.airspace.size_m)
    inside = [b for b in static if b.intersects(bounds)]
    air = Airspace(bounds, cfg.airspace.cells, tuple(inside))
    params = PlannerParams.from_dict(cfg.planner)
    errors = []
    for name in ("start_m", "goal_m"):
        p = np.asarray(getattr(cfg.mission, name))
        for i, b in enumerate(inside):
            if b.contains(p, params.margin_m):
                errors.append(f"mission.{name}: {p.tolist()} is inside building {i} "
                              f"(or within its {params.margin_m:g} m margin)")
    if errors:
        raise ConfigError(errors)
    return air


class Service:
    """The running bridge; start(), then run() until stop() or SIGTERM."""

    def __init__(self, cfg: BridgeConfig, *, static: list[Box] | None = None,
                 status_stream: TextIO | None = None, tty: bool | None = None,
                 exit_when_done: bool = False,
                 on_tick: Callable[[Service], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 http: HttpServer | None = None,
                 clock: Callable[[], float] | None = None,
                 adsb_in: AdsbIn | None = None,
                 ownship_sink: Callable[[ScheduledFrame], None] | None = None) -> None:
        """clock: a simulation's clock in seconds (the fleet's), for the traffic clock, the
        own-ship states' times and every interval the service waits; default the wall clock.
        adsb_in: a frame source other than the configured radio (the fleet pushes what a
        simulated antenna decoded). ownship_sink: where the own-ship frames go instead of the
        configured sink (the fleet's shared channel)."""
        self.cfg = cfg
        self._clock = clock
        self._mono: Callable[[], float] = clock if clock is not None else time.monotonic
        self.params = PlannerParams.from_dict(cfg.planner)
        self.static = load_static(cfg) if static is None else static
        self.airspace = make_airspace(cfg, self.static)
        a = cfg.airspace
        self.origin = Origin(a.origin_lat_deg, a.origin_lon_deg, a.origin_alt_m)
        self.health = Health()
        self.status = StatusLine(self.health, cfg.status.interval_s, status_stream, tty)
        self.record = Record()
        self.exit_when_done = exit_when_done
        self.on_tick = on_tick
        self.on_event = on_event
        self.table = TrafficTable(a.origin_lat_deg, a.origin_lon_deg)
        self.adsb_in = adsb_in if adsb_in is not None else AdsbIn(cfg.radio)
        self.outputs: OutputServers | None = None
        self._http = http  # the caller's HTTP server (the demo's), used instead of json_port
        self.live_map: LiveMap | None = None
        self.broadcast: BroadcastReceiver | None = None
        self.ownship = OwnshipOut(cfg.ownship, self._rng("ownship"), on_frame=ownship_sink)
        self.link: MavLink | None = None
        self.missions: MissionClient | None = None
        self.readiness: ReadinessMonitor | None = None  # the autopilot's readiness and texts
        self._starter: MissionStarter | None = None
        self._upload_backoff: Backoff | None = None
        self.forwarder: AdsbForwarder | None = None
        self.flight = FlightProgress()
        self.mission_current: int | None = None
        self.next_index = 0
        self.vehicle_m: np.ndarray | None = None
        self.broadcast_boxes: dict[str, Box] = {}
        self.broadcast_counts: dict[str, int] = {}
        # The ground station's relayed traffic (broadcast "traffic"), beside our own table.
        self.relayed = RelayedPicture(stale_s=cfg.traffic.stale_s)
        self._flight_seen = False  # MISSION_CURRENT said ACTIVE since our start
        self._stop = threading.Event()
        self._t_start = self._mono()
        self._traffic_now = 0.0
        self._last_expire = 0.0
        self._link_was_up = False
        self._link_retry_at = 0.0
        self.replan_memory = ReplanMemory()
        self.tick_s = TICK_S  # wall seconds between passes of run()'s loop

    # The flight's progress, read-only (FlightProgress changes it through its transitions).
    @property
    def route(self) -> Route | None:
        return self.flight.route

    @property
    def uploaded(self) -> bool:
        return self.flight.uploaded

    @property
    def started(self) -> bool:
        return self.flight.started

    @property
    def done(self) -> bool:
        return self.flight.done

    # ---- life cycle ---------------------------------------------------------------------

    def _rng(self, purpose: str, n: int = 0) -> np.random.Generator:
        """A Generator per purpose and count, so that one part's draws never shift another's."""
        key = sum(purpose.encode())
        return np.random.default_rng([self.cfg.seed, key, n])

    def event(self, text: str) -> None:
        """Log an event and show it above the status line."""
        log.info("%s", text)
        self.record.events.append(text)
        if self.on_event is not None:
            self.on_event(text)
        elif self.status.tty:
            self.status.message(time.strftime("%H:%M:%S ") + text)

    def start(self) -> Service:
        """Open every part; a missing dongle or a port in use raises ServiceError."""
        try:
            self.adsb_in.open()
        except AdsbInError as e:
            raise ServiceError(str(e)) from None
        o = self.cfg.outputs

        def port(p: int) -> int | None:
            return p or None  # 0 in the config turns a server off

        try:
            check_ports(self.cfg)  # readsb on the same Pi: one clear line, exit 2
        except ConfigError:
            self.adsb_in.stop()
            raise
        try:
            self.outputs = OutputServers(
                o.bind, port(o.avr_port), port(o.beast_port), port(o.sbs_port),
                json_path=o.json_file, json_port=port(o.json_port), table=self.table,
                http=self._http).start()
        except OSError as e:
            self.adsb_in.stop()
            raise ServiceError(f"outputs: {e}") from None
        if o.map and self.outputs.http is not None:
            self.live_map = LiveMap(airspace_layer(self.airspace, self.origin, o.tile_url))
            self.live_map.attach(self.outputs.http)
        if self.cfg.broadcast.listen:
            host, bport = parse_listen(self.cfg.broadcast.listen)
            try:
                self.broadcast = BroadcastReceiver(host, bport)
            except OSError as e:
                self.close()
                raise ServiceError(f"broadcast.listen: cannot bind {host}:{bport}: {e}") from None
        try:
            self.ownship.start()
        except OSError as e:
            self.close()
            raise ServiceError(f"ownship: {e}") from None
        m = self.cfg.mavlink
        try:
            self._open_link()
        except ValueError as e:
            self.close()
            raise ServiceError(f"mavlink.connection: {e}") from None
        self.adsb_in.start()
        self._t_start = self._mono()
        self.event(f"started: radio {self.cfg.radio.source}, MAVLink {m.connection}, "
                   f"{len(self.airspace.static)} buildings")
        if self.live_map is not None and self._http is None and self.outputs.http is not None:
            self.event(f"live map: http://{o.bind}:{self.outputs.http.port}/")
        return self

    def _open_link(self) -> None:
        """Open the autopilot link; a port that is not there yet is retried from the loop."""
        m = self.cfg.mavlink
        self._link_retry_at = time.monotonic() + m.timeout_s
        try:
            link = MavLink.open(m.connection, baud=m.baud, wait_heartbeat_s=None,
                                link_timeout_s=m.timeout_s)
        except LinkError as e:
            if self.health.link != "cannot open - retrying":
                self.event(f"MAVLink: {e}; retrying every {m.timeout_s:g} s")
            self.health.link = "cannot open - retrying"
            return
        self.link = link
        self._telemetry = link.subscribe(TELEMETRY)
        # ADS-B OUT from the reader thread: squitters keep their DO-260B rates while this
        # loop is busy (an in-flight upload holds it for seconds over a radio link).
        link.listen(["GLOBAL_POSITION_INT"], self._ownship_state)
        self.readiness = ReadinessMonitor(link)
        self.missions = MissionClient(link)
        if m.forward_adsb:
            self.forwarder = AdsbForwarder(link, self.cfg.ownship.icao,
                                           radius_m=m.forward_radius_m or None)

    def stop(self) -> None:
        """Ask the loop to finish its current step and shut down (safe from a signal handler)."""
        self._stop.set()

    def close(self) -> None:
        """Close every part (idempotent)."""
        self.adsb_in.stop()
        self.ownship.stop()
        if self.live_map is not None:
            self.live_map.update(self, force=True)  # the page keeps the final state
        if self.outputs is not None:
            self.record.outputs_published = self.outputs.published
            self.outputs.stop()
            self.outputs = None
        if self.broadcast is not None:
            self.broadcast.close()
            self.broadcast = None
        if self.link is not None:
            self.link.close()
            self.link = None
        self.status.close()

    def run(self) -> int:
        """The loop; returns the exit code. SIGTERM/SIGINT stop it between steps."""
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                handlers[sig] = signal.signal(sig, lambda *_: self._stop.set())
        try:
            while not self._stop.is_set():
                t = time.monotonic()
                self.step()
                if self.exit_when_done and self.done:
                    break
                self._stop.wait(max(0.0, self.tick_s - (time.monotonic() - t)))
            if self._stop.is_set():
                self.event("stopping (signal)")
        finally:
            for sig, h in handlers.items():
                signal.signal(sig, h)
            self.status.tick(force=True)
            self.close()
        return 0

    # ---- one step -----------------------------------------------------------------------

    def now_s(self) -> float:
        """The traffic clock: the simulation's clock when given, the recording's time for a
        replay, else the wall clock."""
        if self._clock is not None:
            return self._clock()
        if self.cfg.radio.source == "file":
            return self._traffic_now
        return time.time()

    def step(self) -> None:
        """One pass over every part."""
        self._ingest()
        self._poll_broadcast()
        self._telemetry_in()
        now = self.now_s()
        self._forward_traffic(now)
        self._fly()
        h = self.health
        h.aircraft = len(self.table)
        h.dropped_samples = self.adsb_in.dropped_samples
        h.dropped_buffers = self.adsb_in.stats.dropped_buffers
        h.late_buffers = self.adsb_in.stats.late_buffers
        h.radio = self.adsb_in.feed_state
        if self.on_tick is not None:
            self.on_tick(self)
        if self.live_map is not None:
            self.live_map.update(self)
        self.status.tick()

    def _forward_traffic(self, now: float) -> None:
        """ADSB_VEHICLE to the autopilot; a failed send is counted, logged and shown (the
        next tick sends what is due again)."""
        if self.forwarder is None or self.link is None or not self.link.alive:
            return
        try:
            self.forwarder.tick(self.traffic(), now)
        except LinkError as e:
            self.health.forward_failures += 1
            n = self.health.forward_failures
            if n == 1 or n % 100 == 0:  # at 20 ticks/s, every failure would flood the log
                log.warning("ADSB_VEHICLE forwarding failed (%d so far): %s", n, e)

    def _ingest(self) -> None:
        frames = self.adsb_in.drain()
        for f in frames:
            self.table.update(f)
            if self.outputs is not None:
                self.outputs.publish(f)
            self._traffic_now = max(self._traffic_now, f.t_s)
        self.health.frames += len(frames)
        self.record.frames += len(frames)
        now = self.now_s()
        if now - self._last_expire >= 1.0:
            self._last_expire = now
            self.table.expire(now)
        for ac in self.table.aircraft():
            self.record.aircraft_seen.add(ac.icao)

    def _poll_broadcast(self) -> None:
        if self.broadcast is None:
            return
        for b in self.broadcast.poll():
            for oid in b.remove:
                self.broadcast_boxes.pop(oid, None)
            for oid, box in b.obstacles.items():
                self.broadcast_boxes[oid] = box
                self.record.broadcast_boxes[oid] = box
                self.event(f"broadcast: sudden obstacle {oid} at {list(box.min_m)} "
                           f"size {list(box.size_m)}")
            self.broadcast_counts.update(b.uav_counts)
            self.relayed.update(b.traffic, self.now_s())

    def _ownship_state(self, msg: MAVLink_message) -> None:
        """One GLOBAL_POSITION_INT to ADS-B OUT (on the link's reader thread)."""
        # On a shared simulated channel every transmitter keeps the one clock.
        ship_t = self._clock() if self._clock is not None else self._mono() - self._t_start
        self.ownship.update(ownstate_from_global_position(
            msg, self.cfg.ownship.icao, self.cfg.ownship.callsign, ship_t,
            category=int(self.cfg.ownship.emitter[1])))

    def _telemetry_in(self) -> None:
        link = self.link
        if link is None:
            if time.monotonic() >= self._link_retry_at:
                self._open_link()
            return
        alive = link.alive
        if alive and not self._link_was_up:
            self.event(f"MAVLink: autopilot system {link.target_system} is up")
            if self.record.link_drops:
                # The autopilot may have rebooted or lost the mission while we were apart.
                self.flight.link_restored()
        elif not alive and self._link_was_up:
            self.record.link_drops += 1
            self.event("MAVLink: link lost - retrying")
        self._link_was_up = alive
        self.health.link = (f"up sys {link.target_system}" if alive else
                            "lost - retrying" if self.record.link_drops else "down")
        if self.readiness is not None:
            self.readiness.poll(0.0)  # logs the autopilot's warnings as MAVProxy shows them
        while (msg := self._telemetry.get(0)) is not None:
            kind = msg.get_type()
            # The mission's items stand for our route's waypoints only while the vehicle
            # holds our mission.
            route, layout = self.flight.route, self.flight.layout
            if not self.uploaded:
                route, layout = None, None
            if kind == "GLOBAL_POSITION_INT":
                t = self._mono() - self._t_start
                lla = [msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0]
                self.vehicle_m = geodetic_to_enu(lla, self.origin)[0]
                if self.forwarder is not None:
                    self.forwarder.own_position = (lla[0], lla[1])
                if self.started:
                    e_m, n_m, u_m = (float(v) for v in self.vehicle_m)
                    self.record.track_m.append((t, e_m, n_m, u_m))
            elif kind == "MISSION_CURRENT" and layout is not None and route is not None:
                self.mission_current = int(msg.seq)
                self.next_index = min(layout.index_of(self.mission_current),
                                      len(route.waypoints()) - 1)
                if self.started:
                    # MISSION_ITEM_REACHED is sent once; if the link was down then, the
                    # streamed MISSION_CURRENT still tells: past the goal item, or complete.
                    # (ArduCopter resets the mission on disarm after landing: seq 0 then, its
                    # state still COMPLETE; a COMPLETE seen before this flight ran counts not.)
                    state = getattr(msg, "mission_state", 0)
                    self._flight_seen |= state == MISSION_STATE_ACTIVE
                    if self.mission_current > self._goal_seq():
                        self._goal_reached()
                    if state == MISSION_STATE_COMPLETE and self._flight_seen:
                        self._goal_reached()
                        self._mission_complete()
            elif kind == "MISSION_ITEM_REACHED" and layout is not None:
                if int(msg.seq) >= self._goal_seq():
                    self._goal_reached()
                if int(msg.seq) >= layout.count - 1:
                    self._mission_complete()

    def _goal_seq(self) -> int:
        layout, route = self.flight.layout, self.flight.route
        assert layout is not None and route is not None
        return layout.seq_of(len(route.waypoints()) - 1)

    def _goal_reached(self) -> None:
        if not self.record.goal_reached:
            self.record.goal_reached = True
            self.record.goal_s = self._mono()
            self.event("goal reached")

    def _mission_complete(self) -> None:
        if not self.done:
            self.flight.finished()
            self.health.plan = "mission complete"
            self.event("mission complete")

    # ---- planning and flying ------------------------------------------------------------

    def sudden_obstacles(self) -> dict[str, Box]:
        """Traffic safety boxes and broadcast obstacles, by id."""
        tr = traffic_obstacles(self.traffic(), self.origin, self.airspace, self.now_s(),
                               self.cfg.traffic, self.cfg.ownship.icao)
        out = {f"{icao:06X}": b for icao, b in tr.items()}
        out.update(self.broadcast_boxes)
        return out

    def counts(self) -> np.ndarray:
        """AEC_n for SSP, from our traffic and the ground station's counts."""
        return uav_counts(self.traffic(), self.origin, self.airspace,
                          self.broadcast_counts, self.cfg.ownship.icao)

    def traffic(self) -> list[Aircraft]:
        """What we know of the traffic: our own table, and the ground station's relay of what
        it decoded where that is fresher."""
        return self.relayed.merged(self.table.aircraft(), self.now_s())

    def _traffic_settled(self) -> bool:
        """Time for the first plan: after plan_after_s of listening, as with a radio; a file
        replayed as fast as it decodes is heard to its end first (radio.realtime = false)."""
        if self.cfg.radio.source == "file" and not self.cfg.radio.realtime:
            return self.adsb_in.eof.is_set() and self.adsb_in.frames.empty()
        return self._mono() - self._t_start >= self.cfg.mission.plan_after_s

    def _fly(self) -> None:
        if self.done:
            return
        link = self.link
        alive = link is not None and link.alive
        route = self.flight.route
        if route is None:
            if not self._traffic_settled():
                self.health.plan = "listening"
                return
            self._plan()
            return
        if self.flight.verify_pending and alive:
            self._verify_mission()
            return
        if not self.uploaded:
            if alive:
                self._upload()
            else:
                self.health.plan = "planned, waiting for the autopilot"
            return
        if self.cfg.mission.autostart and not self.started and alive:
            self._start_mission()
            return
        if self.started and alive:
            pending = self.replan_memory.pending
            if pending is not None:
                if pending.backoff.due():
                    pending.tries += 1
                    self._update_in_flight(pending.route, pending.infos,
                                           check_holding=pending.holding)
                return
            self._watch_route()
            total = len(route.waypoints()) - 1
            self.health.plan = f"flying wp {self.next_index}/{total}"

    def _plan(self) -> None:
        self.health.plan = "planning"
        self.status.tick(force=True)
        sudden = self.sudden_obstacles()
        counts = self.counts()
        t0 = time.perf_counter()
        mc = self.cfg.mission
        try:
            route, infos = plan_initial(self.airspace, counts, np.asarray(mc.start_m),
                                        np.asarray(mc.goal_m), self.params, self._rng("plan"),
                                        sudden, progress=self._plan_progress)
        except PlanError as e:
            self.health.plan = "no route"
            self.event(f"planning failed: {e}")
            self.flight.finished()
            return
        self.record.plan_time_s = time.perf_counter() - t0
        self.record.traffic_boxes = {k: v for k, v in sudden.items()
                                     if k not in self.broadcast_boxes}
        self.record.initial_route = route
        self.record.replans.extend(infos)
        # Every obstacle the first plan clears was planned around (in PSO-RRT's cost, or by a
        # detour): from now on it is checked against the planned waypoints, like a detour's.
        wps = route.waypoints()
        for oid, box in sudden.items():
            if path_is_clear(wps, [box], self.params.margin_m):
                self.replan_memory.avoided[oid] = box
        self.flight.planned(route)
        self.record.route = route
        occupied = {int(n) + 1: int(c) for n, c in enumerate(counts) if c}
        self.event(f"planned: cells {route.cells}, {len(route.waypoints())} waypoints, "
                   f"{route.length_m():.0f} m, plan cost {route.plan_cost:.2f}, "
                   f"UAV counts {occupied}, {len(sudden)} sudden obstacles, "
                   f"{len(infos)} detours, {self.record.plan_time_s:.1f} s")
        self.health.plan = "planned"

    def _plan_progress(self, done: int, total: int) -> None:
        self.health.plan = f"planning cell {done}/{total}"
        self.status.tick()

    def _mission(self, route: Route | None = None) -> tuple[list, MissionLayout]:
        """The mission items of `route` (default: the current one) and their layout."""
        route = self.flight.route if route is None else route
        assert route is not None and self.link is not None
        return route_mission(route, self.origin, frame=self.cfg.mavlink.mission_frame,
                             end=self.cfg.mission.end, home_item=not self.link.is_px4)

    def _upload(self) -> None:
        bo = self._upload_backoff
        if bo is not None and not bo.due():
            return
        items, layout = self._mission()
        self.health.plan = f"uploading {len(items)} items"
        self.status.tick(force=True)
        try:
            assert self.missions is not None  # made with the link, before any plan
            self.missions.upload(items, verify=True)
        except (LinkError, RuntimeError) as e:
            # The vehicle drops a transfer it does not finish (mission protocol timeouts), so
            # nothing half-uploaded stays behind; try again when the link is back. ArduPilot
            # refuses a mission before its GPS fix: retried with backoff, its state shown.
            if bo is None or bo.left_s() <= 0:
                bo = self._upload_backoff = Backoff.within(120.0)
            bo.failed()
            why = self.readiness.state.describe() if self.readiness is not None else ""
            self.event(f"upload failed, will retry: {e}; vehicle: {why}")
            return
        self._upload_backoff = None
        self.flight.uploaded_as(layout)
        self.record.missions_uploaded += 1
        self.health.plan = "uploaded"
        self.event(f"mission uploaded: {len(items)} items")

    def _verify_mission(self) -> None:
        """After the link came back, or after an in-flight update not read back while the
        vehicle held: does the vehicle hold our mission? If not, put it back (in flight:
        holding, read back before it resumes, at the waypoint it was flying to)."""
        items, _ = self._mission()
        why = self.flight.verify_reason
        try:
            assert self.missions is not None  # made with the link, before any plan
            got = self.missions.download()
        except (LinkError, RuntimeError) as e:
            self.event(f"mission check {why} failed, will retry: {e}")
            return
        self.flight.verified()
        link = self.link
        assert link is not None
        diffs = mission_differences(items, got, is_px4=link.is_px4,
                                    is_ardupilot=link.is_ardupilot)
        if not diffs:
            self.event(f"mission check {why}: the vehicle holds our mission")
            return
        self.event(f"mission check {why}: {diffs[0]}; uploading again")
        if self.started and self.flight.route is not None:
            self._update_in_flight(self.flight.route, [], check_holding=True)
        else:
            self.flight.mission_lost()

    def _start_mission(self) -> None:
        """Arm when the vehicle lets us (backoff, its reason shown), then AUTO and start; a
        failure after arming on the ground disarms (mavlink_bridge.commands.MissionStarter)."""
        link = self.link
        assert link is not None and self.readiness is not None and self.missions is not None
        if self._starter is None:
            self._starter = MissionStarter(link, self.readiness, self.missions,
                                           say=self.event)
        try:
            started = self._starter.step()
        except NotReadyError as e:
            self.event(f"{e}; still trying")
            self._starter = None
            return
        except (LinkError, RuntimeError) as e:
            self.event(f"mission start failed, will retry: {e}")
            self._starter.backoff.failed()
            return
        if not started:
            self.health.plan = f"waiting to arm: {self._starter.reason}"
            return
        self.flight.started_flying()
        self.record.started_s = self._mono()
        self.event("armed, AUTO, mission started")

    def _watch_route(self) -> None:
        """On entering a cell, let SSP's sliding window re-route; then bend the route around
        every sudden obstacle that blocks the rest of it; update the mission if either did."""
        assert self.flight.route is not None
        now = self._mono()
        if now - self.replan_memory.last_s < self.cfg.mission.replan_min_interval_s:
            return
        if self.next_index == 0:
            # Still taking off (NAV_TAKEOFF current), maybe still on the pad: ArduPilot
            # refuses AUTO on the ground past NAV_TAKEOFF ("Auto: Missing Takeoff Cmd"), so
            # an update now would leave the vehicle holding there. Checked once it flies.
            return
        route = self.flight.route
        infos: list[ReplanInfo] = []
        cell = route.cell_at(self.next_index)
        if cell != self.replan_memory.cell_seen and self.cfg.mission.window:
            self.replan_memory.cell_seen = cell
            rerouted = window_reroute(route, self.airspace, self.next_index, self.counts(),
                                      np.asarray(self.cfg.mission.goal_m), self.params,
                                      self._rng("window", self.replan_memory.count),
                                      self.sudden_obstacles())
            if rerouted is not None:
                self.replan_memory.count += 1
                self.event(f"SSP window: new cells ahead {rerouted.cells}")
                infos.append(ReplanInfo("ssp-window", rerouted.cells, [], self.next_index,
                                        0.0, "sliding window re-route"))
                route = rerouted
                self.replan_memory.avoided.clear()  # a new tail has bent around nothing yet
        sudden = self.sudden_obstacles()
        # An obstacle the route was already bent around is checked against the planned
        # waypoints only: the vehicle cuts corners by its waypoint radius, and chasing that
        # would re-plan around the same box on every tick.
        fresh = {k: b for k, b in sudden.items() if self.replan_memory.avoided.get(k) != b}
        done = {k: b for k, b in sudden.items() if k not in fresh}
        m = self.params.margin_m
        hits = route_conflicts(route, self.next_index, self.vehicle_m, fresh, m)
        hits += route_conflicts(route, self.next_index, None, done, m)
        for oid in hits:
            if self.replan_memory.failed.get(oid) == sudden[oid]:
                continue  # the same box already proved unavoidable; say it once
            others = [b for k, b in sudden.items() if k != oid]
            try:
                route, info = avoid(route, self.airspace, self.next_index, self.vehicle_m, oid,
                                    sudden[oid], others, self.params,
                                    self._rng("replan", self.replan_memory.count))
            except PlanError as e:
                self.replan_memory.failed[oid] = sudden[oid]
                self.event(f"re-plan around {oid} failed: {e}")
                continue
            finally:
                self.replan_memory.count += 1
            if info is not None:
                infos.append(info)
                self.replan_memory.avoided[oid] = sudden[oid]
        if not infos:
            return
        self.replan_memory.last_s = now
        self._update_in_flight(route, infos)

    def _update_in_flight(self, route: Route, infos: list[ReplanInfo],
                          check_holding: bool = False) -> None:
        """Send `route` to the flying vehicle (held meanwhile; replan_in_flight), read back
        while it holds if `check_holding` or mission.check_updates is "holding", else marked
        for a check once it flies again."""
        holding = check_holding or self.cfg.mission.check_updates == "holding"
        resume = self.next_index
        items, layout = self._mission(route)
        resume_seq = layout.seq_of(max(1, resume))
        assert self.link is not None  # in flight: the link exists
        t0 = self._mono()
        try:
            replan_in_flight(self.link, items, resume_seq, client=self.missions, verify=holding)
        except (LinkError, CommandTimeout, RuntimeError) as e:
            mem = self.replan_memory
            if mem.pending is None or mem.pending.route is not route:
                mem.pending = PendingUpdate(route, infos, holding=check_holding)
            mem.pending.backoff.failed()
            self.event(f"in-flight update failed (try {mem.pending.tries}), will retry: {e}")
            return
        if self.replan_memory.pending is not None:
            self.event(f"in-flight update taken on try {self.replan_memory.pending.tries}")
            self.replan_memory.pending = None
        took_s = self._mono() - t0
        self.record.updates_s.append((t0, took_s))
        self.flight.route_updated(route, layout, checked=holding)
        self.record.missions_uploaded += 1
        self.record.route = route
        self.record.replans.extend(infos)
        if not infos:
            self.event(f"mission restored in flight, resuming at seq {resume_seq}")
            return
        h = self.health
        h.replans += 1
        h.last_replan = (time.strftime("%H:%M:%S") + " around "
                         + ", ".join(i.obstacle_id for i in infos))
        for i in infos:
            self.event(f"re-planned around {i.obstacle_id}: cells {i.cells} changed "
                       f"(waypoints {i.changed_waypoints[:1]}..{i.changed_waypoints[-1:]}), "
                       f"{i.time_s * 1000:.0f} ms; mission updated in {took_s:.1f} s, "
                       f"resuming at seq {resume_seq}")


def run_service(cfg: BridgeConfig, check_only: bool = False) -> int:
    """`adsb-bridge run`: validate, start, loop until SIGTERM; returns the exit code."""
    static = load_static(cfg)
    air = make_airspace(cfg, static)
    problems = path_problems(cfg)
    if (why := planner_problem(cfg, len(air.static))) is not None:
        problems.append(why)
    if problems:
        raise ConfigError(problems)
    if check_only:
        check_ports(cfg)  # a held output port: one line that names readsb's defaults
        busy = busy_ports(cfg)  # every socket it binds
        if busy:
            raise ConfigError(busy)
        print(f"configuration OK: {len(air.static)} buildings in the airspace, radio "
              f"{cfg.radio.source}, MAVLink {cfg.mavlink.connection}, ADS-B OUT sink "
              f"{cfg.ownship.sink}")
        return 0
    svc = Service(cfg, static=static)
    svc.start()
    return svc.run()
