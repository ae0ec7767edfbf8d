"""`adsb-bridge fleet`: the loop that flies the fleet and the run's outputs.

A run: UAV k's vehicle and service start at its take-off time; the services plan, upload,
arm and fly on their own threads (rpi.fleet.node). This loop, on the fleet's sim clock:
samples every vehicle's true position; turns the frames the services' ADS-B OUT handed over
into bursts; lets every receiver decode the channel up to `lag_s` behind now (a frame is
handed over once its UAV's next telemetry state is in, so the lag keeps every burst ahead of
the stretch it belongs to); the ground station broadcasts its counts once a second; onboard
antennas push what they decoded into their own UAV's service. Once a sim second it records
a sample (rpi.fleet.record). The truth goes only into the record.

The sim clock is the wall clock times `speedup` (the vehicles run on it too); the ratio
actually kept is measured and reported.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from adsb.channel import Burst, LinkBudget
from planner.airspace import Airspace
from rpi.fleet.channel_worker import GROUND, ChannelProcess, Reply, Request
from rpi.fleet.node import UavNode, stop_nodes, vehicle_positions_m
from rpi.fleet.radio import Antenna, GroundStation, Tracks, Transmitters, picture_errors_m
from rpi.fleet.record import FleetRecord, Squitters
from rpi.fleet.report import build_report, json_ready, save_report
from rpi.fleet.scenario import FleetScenario, build_scenario
from rpi.plots import plot_fleet
from rpi.service import Service
from rpi.view import uav_counts

RECEIVERS = ("ground", "onboard", "both")
WINDOWS = ("on", "off", "both")
LOOP_S = 0.05  # wall seconds between passes of the loop
MEMORY_EVERY_S = 10.0  # sim seconds between memory samples (report.json "memory")


@dataclass(frozen=True)
class FleetOptions:
    """What the command line sets."""

    uavs: int = 50
    seed: int = 1
    out_dir: Path = Path("fleet-out")
    receivers: str = "ground"
    duration_s: float | None = None  # sim seconds; None: until every UAV is down
    window: str = "both"
    speedup: float = 1.0
    launch_window_s: float = 200.0
    lag_s: float = 1.0  # the channel is decoded this far behind now (sim seconds)
    sample_s: float = 1.0
    max_s: float = 1800.0  # give up (and say so) after this much sim time
    # Each vehicle's ADS-B avoidance on (rpi.fleet.node.AVOIDANCE_PARAMS), its service
    # forwarding its traffic to it, and with a ground receiver the ground station relaying
    # the traffic it decoded to every UAV in its broadcast (rpi.broadcast "traffic", off the
    # 1090 MHz channel, as TIS-B/ADS-R rebroadcast).
    avoidance: bool = True
    budget: LinkBudget = field(default_factory=LinkBudget)  # every transmitter and receiver

    @property
    def modes(self) -> tuple[str, ...]:
        return ("ground", "onboard") if self.receivers == "both" else (self.receivers,)

    @property
    def windows(self) -> tuple[bool, ...]:
        return {"on": (True,), "off": (False,), "both": (True, False)}[self.window]


class SimClock:
    """Sim seconds: the wall clock since start() times the speedup."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._t0 = time.monotonic()

    def start(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.speedup


@dataclass
class RunStats:
    """What one run cost."""

    sim_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    rss_start_mib: float = 0.0
    rss_end_mib: float = 0.0
    bursts: int = 0
    late_bursts: int = 0
    broadcasts: int = 0
    failed: int = 0  # UAVs whose service found no route or stopped
    interrupted: bool = False  # Ctrl-C ended the run
    # Most sim seconds between now and the newest decoded frame the channel had delivered
    # (lag_s plus one loop pass when the channel's process keeps up).
    channel_behind_s: float = 0.0
    # The vehicles' own sim time over the fleet's, summed over the UAVs: 1.0 when every
    # vehicle kept the sim clock (the machine kept up), less when vehicles were starved.
    vehicle_time_kept: float = 0.0
    samples_skipped: int = 0  # record samples missed while the loop was stalled
    passes: int = 0  # passes of the loop
    pass_p95_s: float = 0.0  # wall time of one pass, 95th percentile
    behind_s: float = 0.0  # longest a pass ran over its LOOP_S


def rss_mib(pid: int | None = None) -> float:
    """Current resident set of this process, or of process pid (from /proc; peak RSS only
    grows); 0 for a pid that is gone."""
    try:
        with open(f"/proc/{'self' if pid is None else pid}/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        if pid is not None:
            return 0.0
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def cpu_s() -> float:
    """User + system CPU of this process and of its children that have ended."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        r = resource.getrusage(who)
        total += r.ru_utime + r.ru_stime
    return total


def plan_counts(svc: Service) -> np.ndarray:
    """The counts a service plans with now (Service.counts), read from the fleet's thread:
    its broadcast counts are copied first (its own thread updates them)."""
    return uav_counts(svc.table.aircraft(), svc.origin, svc.airspace,
                      dict(svc.broadcast_counts), svc.cfg.ownship.icao)


class FleetRun:
    """One run: one receiver set-up, the window on or off."""

    def __init__(self, scn: FleetScenario, opts: FleetOptions, window: bool,
                 progress: Callable[[str], None]) -> None:
        self.scn, self.opts, self.window = scn, opts, window
        self.progress = progress
        n = scn.n_uavs
        from planner.params import PlannerParams

        self.record = FleetRecord(icaos=scn.icaos, starts_m=scn.starts_m, goals_m=scn.goals_m,
                                  takeoffs_s=scn.takeoffs_s, n_cells=scn.airspace.n_cells,
                                  margin_m=PlannerParams().margin_m, window=window,
                                  modes=opts.modes)
        self.clock = SimClock(opts.speedup)
        rng = np.random.default_rng([opts.seed, 15, int(window)])
        self.tx = Transmitters(scn, rng)
        # A frame is handed over when its UAV's next telemetry state is in (5 Hz) and its
        # service's loop has passed (10 Hz): well under a wall second on a loaded machine.
        self.lag_s = max(opts.lag_s, 1.0 * opts.speedup)
        self.tracks = Tracks(n, history_s=2.0 * self.lag_s + 2.0)
        self.ground = GroundStation(scn.airspace)
        self.channel: ChannelProcess | None = None
        self.tallies: dict[int, tuple[int, int]] = {}  # antenna -> (heard, decoded)
        self._asked_until = -np.inf  # until_s of the request whose reply comes next
        self._retire: list[int] = []  # onboard antennas whose UAV left the fleet
        self._time_kept = (0.0, 0.0)  # summed over UAVs: fleet sim s, vehicles' own sim s
        self.onboard: list[Antenna | None] = [None] * n
        self.nodes: list[UavNode | None] = [None] * n
        self.finished = [False] * n
        self.stats = RunStats()
        self._devnull: TextIO = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
        self._next_sample = 0.0
        self._next_broadcast = 0.0
        self._next_memory_s = 0.0
        self._last_counts = np.zeros(scn.airspace.n_cells)
        self._horizon_done = -np.inf  # the channel is decoded up to here
        self._pending: list[Burst] = []  # bursts not yet decoded (sent after the horizon)
        self._backlog: list[Burst] = []  # before the horizon, waiting for the channel's process
        self._pass_s: deque[float] = deque(maxlen=20_000)
        # At each sample: the largest count any flying UAV's service plans with (its
        # counts(): its own picture and the broadcast) - from what was decoded only.
        self.plan_counts_max: list[int] = []
        self.events: list[list[str]] = [[] for _ in range(n)]  # each service's, kept at stop

    # ---- the loop -------------------------------------------------------------------------

    def run(self) -> FleetRecord:
        st = self.stats
        self.channel = ChannelProcess(self.opts.budget, self.opts.seed)
        self.channel.finish(Request([], -np.inf, {}))  # up and its imports done
        st.rss_start_mib = rss_mib()
        cpu0, wall0 = cpu_s(), time.perf_counter()
        self.clock.start()
        end_s = self.opts.duration_s if self.opts.duration_s is not None else self.opts.max_s
        shown = -1.0
        try:
            try:
                while True:
                    t_loop = time.monotonic()
                    now = self.clock.now()
                    self._spawn(now)
                    self._step(now)
                    took = time.monotonic() - t_loop
                    self._pass_s.append(took)
                    st.behind_s = max(st.behind_s, took - LOOP_S)
                    if now - shown >= 1.0 * self.opts.speedup:
                        shown = now
                        self.progress(self._status(now, time.perf_counter() - wall0))
                    if all(self.finished) or now >= end_s:
                        st.sim_s, st.wall_s = now, time.perf_counter() - wall0
                        break
                    time.sleep(max(0.0, LOOP_S - (time.monotonic() - t_loop)))
            except KeyboardInterrupt:  # Ctrl-C ends the run early; what was flown is reported
                st.sim_s, st.wall_s = self.clock.now(), time.perf_counter() - wall0
                st.interrupted = True
                self.progress(f"interrupted at sim {st.sim_s:.0f} s; finishing the run's report")
            if not all(self.finished) and self.opts.duration_s is None and not st.interrupted:
                self.progress(f"not every UAV down after {self.opts.max_s:g} sim s; stopping")
            self._flush_channel()
        finally:
            if self.channel is not None:
                self.channel.close()
            for node in self.nodes:
                if node is not None:
                    self._kept(node)
            stop_nodes([n for n in self.nodes if n is not None])
            for k, node in enumerate(self.nodes):
                if node is not None:
                    self.events[k] = list(node.events)
            fleet_s, vehicle_s = self._time_kept
            st.vehicle_time_kept = vehicle_s / fleet_s if fleet_s > 0 else float("nan")
            self.ground.close()
            self._devnull.close()
        st.passes = len(self._pass_s)
        st.pass_p95_s = float(np.percentile(self._pass_s, 95)) if self._pass_s else 0.0
        st.cpu_s = cpu_s() - cpu0  # the channel's process joined: counted in
        st.rss_end_mib = rss_mib()
        self._finish()
        return self.record

    def _spawn(self, now: float) -> None:
        """Boot the vehicle and start the service of every UAV whose take-off time has come."""
        ground_mode = "ground" in self.opts.modes
        for k, t in enumerate(self.scn.takeoffs_s):
            if self.nodes[k] is None and not self.finished[k] and t <= now:
                node = UavNode(self.scn, k, seed=self.opts.seed, clock=self.clock.now,
                               speedup=self.opts.speedup, window=self.window,
                               listen_broadcast=ground_mode, on_frame=self.tx.put,
                               avoid=self.opts.avoidance)
                node.start(self._devnull)
                self.nodes[k] = node
                if "onboard" in self.opts.modes:
                    self.onboard[k] = Antenna(k, self.scn.starts_m[k] * (1, 1, 0),
                                              own_icao=self.scn.icaos[k])

    def _step(self, now: float) -> None:
        pos, airborne = vehicle_positions_m(self.nodes)
        self.tracks.add(now, pos)
        horizon = now - self.lag_s
        bursts = self.tx.bursts(self.tracks, self._horizon_done)
        self._horizon_done = max(self._horizon_done, horizon)
        self._pending += bursts
        ready = [b for b in self._pending if b.t_s < horizon]
        self._pending = [b for b in self._pending if b.t_s >= horizon]
        for k, ant in enumerate(self.onboard):
            if ant is not None and not np.isnan(pos[k]).any():
                ant.pos_m = (float(pos[k][0]), float(pos[k][1]), float(pos[k][2]))
        assert self.channel is not None
        self._backlog += ready
        if self.channel.ready():
            reply = self.channel.exchange(Request(self._backlog, horizon, self._antennas(),
                                                  self._retire))
            self._backlog, self._retire = [], []
            if reply is not None:
                self._apply(reply, self._asked_until)
                self.stats.channel_behind_s = max(self.stats.channel_behind_s,
                                                  now - self._asked_until)
            self._asked_until = horizon
        if "ground" in self.opts.modes and horizon >= self._next_broadcast:
            self._next_broadcast = horizon + 1.0
            ports = [(n.broadcast_port, n.icao) for n in self.nodes
                     if n is not None and n.running and n.broadcast_port is not None]
            self._last_counts = self.ground.broadcast(ports, now, relay=self.opts.avoidance)
        self._track_uploads(now)
        flying = pos.copy()
        flying[~airborne] = np.nan
        self.record.check_separation(now, flying)
        self._land(now, airborne)
        if horizon >= self._next_sample:
            # After a stalled pass, the samples missed are skipped (counted), not taken late:
            # the true positions are kept only a few seconds back.
            while horizon >= self._next_sample + self.opts.sample_s:
                self._next_sample += self.opts.sample_s
                self.stats.samples_skipped += 1
            self._sample(self._next_sample)
            self._next_sample += self.opts.sample_s

    def _antennas(self) -> dict[int, tuple[tuple[float, float, float], int | None]]:
        out: dict[int, tuple[tuple[float, float, float], int | None]] = {}
        if "ground" in self.opts.modes:
            out[GROUND] = (self.ground.antenna.pos_m, None)
        for ant in self.onboard:
            if ant is not None:
                out[ant.key] = (ant.pos_m, ant.own_icao)
        return out

    def _apply(self, reply: Reply, until_s: float) -> None:
        """A pass's decoded frames: the ground station's into its table, each UAV's into its
        own table and its service."""
        self.tallies.update(reply.tallies)
        for key, frames in reply.frames.items():
            if key == GROUND:
                self.ground.antenna.take(frames, until_s)
                continue
            ant = self.onboard[key]
            if ant is None:
                continue  # its UAV has left the fleet
            ant.take(frames, until_s)
            node = self.nodes[key]
            if node is not None and node.adsb_in is not None:
                node.adsb_in.push(frames)

    def _flush_channel(self) -> None:
        """The end of the run: decode what the receivers still hold."""
        assert self.channel is not None
        for reply in self.channel.finish(Request(self._backlog + self._pending, np.inf,
                                                 self._antennas(), self._retire)):
            self._apply(reply, self.clock.now())
        self._pending, self._backlog = [], []

    def _track_uploads(self, now: float) -> None:
        """Each mission the service uploaded: the first route, then every in-flight update."""
        for k, node in enumerate(self.nodes):
            svc = node.service if node is not None else None
            if svc is None or node is None:
                continue
            n = svc.record.missions_uploaded
            route = svc.record.route
            if n > node.uploads_seen and route is not None:
                self.record.planned(k, now, route.waypoints(), replan=node.uploads_seen > 0)
                node.uploads_seen = n

    def _land(self, now: float, airborne: np.ndarray) -> None:
        """A UAV whose service is done (mission complete, or no route) leaves the fleet."""
        for k, node in enumerate(self.nodes):
            if node is None or not node.done or airborne[k]:
                continue
            if node.service is not None and node.service.record.goal_reached:
                self.record.landed(k, now)
            else:
                self.stats.failed += 1
                self.progress(f"UAV {k}: " + (node.events[-1] if node.events else "stopped"))
            self._kept(node)
            node.stop()
            self.events[k] = list(node.events)
            self.nodes[k] = None
            self._retire_antenna(k)
            self.finished[k] = True

    def _kept(self, node: UavNode) -> None:
        """What a node's vehicle did, taken when it leaves: the sim time it kept, and its
        avoidance manoeuvres."""
        u = self.record.uavs[node.k]
        u.avoidance_manoeuvres = node.vehicle.avoidance.manoeuvres
        u.traffic_reports = node.vehicle.received["ADSB_VEHICLE"]
        u.traffic_heard = set(node.vehicle.adsb_in.heard)
        u.modes = [(node.started_at_s + t, m, by) for t, m, by in node.vehicle.mode_log]
        if node.service is not None:
            u.updates_s = list(node.service.record.updates_s)
        fleet_s, vehicle_s = node.time_kept()
        self._time_kept = (self._time_kept[0] + fleet_s, self._time_kept[1] + vehicle_s)

    def _retire_antenna(self, k: int) -> None:
        if self.onboard[k] is not None:
            self._retire.append(k)  # the channel's process decodes what it still holds
        self.onboard[k] = None

    def _sample(self, t_s: float) -> None:
        """One record sample at t_s (the channel has been decoded up to it)."""
        truth = np.full((self.scn.n_uavs, 3), np.nan)
        for k, node in enumerate(self.nodes):
            if node is None:
                continue
            p = self.tracks.at(k, t_s)
            s = node.vehicle.state
            if p is not None and s.armed and s.rel_alt_m > 0.2:
                truth[k] = p
        from planner.airspace import aec_counts

        inside = truth[~np.isnan(truth).any(axis=1)]
        true_counts = aec_counts(self.scn.airspace, inside) if len(inside) else \
            np.zeros(self.scn.airspace.n_cells, int)
        decoded: dict[str, np.ndarray] = {}
        errors: dict[str, np.ndarray] = {}
        if "ground" in self.opts.modes:
            decoded["ground"] = self._last_counts
            errors["ground"] = np.array(picture_errors_m(self.ground.antenna.table, truth,
                                                         self.scn.icaos))
        if "onboard" in self.opts.modes:
            rows = np.full((self.scn.n_uavs, self.scn.airspace.n_cells), np.nan)
            errs: list[float] = []
            for k, ant in enumerate(self.onboard):
                if ant is None or np.isnan(truth[k]).any():
                    continue
                node = self.nodes[k]
                svc = node.service if node is not None else None
                if svc is None:
                    continue
                rows[k] = plan_counts(svc)
                errs += picture_errors_m(svc.table, truth, self.scn.icaos, own=k)
            decoded["onboard"] = rows
            errors["onboard"] = np.array(errs)
        held = [int(np.max(plan_counts(n.service))) for k, n in enumerate(self.nodes)
                if n is not None and n.service is not None and not np.isnan(truth[k]).any()]
        self.plan_counts_max.append(max(held, default=0))
        self.record.tick(t_s, true_pos_m=truth, true_counts=true_counts,
                         decoded_counts=decoded, picture_errors_m=errors)
        if t_s >= self._next_memory_s:  # the fleet's process and the channel's, together
            self._next_memory_s = t_s + MEMORY_EVERY_S
            pid = self.channel.pid if self.channel is not None else None
            self.record.memory(t_s, rss_mib() + (rss_mib(pid) if pid is not None else 0.0))

    def _finish(self) -> None:
        rec, st = self.record, self.stats
        st.bursts, st.late_bursts, st.broadcasts = self.tx.sent, self.tx.late, self.ground.sent
        rec.sim_s, rec.wall_s = st.sim_s, st.wall_s
        rec.speedup, rec.vehicle_time_kept = self.opts.speedup, st.vehicle_time_kept
        if "ground" in self.opts.modes:
            rec.squitters["ground"] = Squitters(*self.tallies.get(GROUND, (0, 0)))
        if "onboard" in self.opts.modes:
            on = [v for k, v in self.tallies.items() if k != GROUND]
            rec.squitters["onboard"] = Squitters(sum(h for h, _ in on), sum(d for _, d in on))

    def _status(self, now: float, wall_s: float) -> str:
        up = sum(1 for n in self.nodes if n is not None)
        down = sum(1 for u in self.record.uavs if u.landed_s is not None)
        heard, decoded = self.tallies.get(GROUND, (0, 0))
        share = f"{decoded / heard:6.1%}" if heard else "   -  "
        fleet_s, vehicle_s = self._time_kept
        for n in self.nodes:
            if n is not None:
                f, v = n.time_kept()
                fleet_s, vehicle_s = fleet_s + f, vehicle_s + v
        kept = f"{vehicle_s / fleet_s:5.3f}" if fleet_s > 0 else "  -  "
        return (f"window {'on ' if self.window else 'off'} sim {now:6.0f} s  up {up:2d}  "
                f"landed {down:2d}/{self.scn.n_uavs}  decoded {share}  "
                f"sim/wall {now / max(wall_s, 1e-9):4.2f} (vehicles kept {kept})  min sep "
                f"{self.record.min_separation_m:5.1f} m")


def write_outputs(out_dir: Path, records: list[FleetRecord], config: dict[str, Any],
                  airspace: Airspace | None = None) -> Path:
    """report.json (rpi.fleet.report, with what only the runner knows: each run's costs, the
    largest count each UAV's service planned with, each UAV's service events) and the
    figures (rpi.plots.plot_fleet) in out_dir."""
    extra = ("stats", "plan_counts_max", "events")
    report = build_report(records, {k: v for k, v in config.items() if k not in extra})
    none = [None] * len(records)
    for run, st, held, ev in zip(report["runs"], config.get("stats", none),
                                 config.get("plan_counts_max", none),
                                 config.get("events", none), strict=True):
        if st is not None:
            run["cost"] = json_ready(asdict(st), "stats")
        if held is not None:
            run["plan_counts_max"] = [int(c) for c in held]
        if ev is not None:  # each UAV's service events (plans, uploads, re-plans, failures)
            for u, e in zip(run["uavs"], ev, strict=True):
                u["events"] = list(e)
    path = save_report(out_dir, report)
    plot_fleet(out_dir, records, airspace=airspace)
    return path


class Progress:
    """One status line, rewritten in place on a terminal; messages print above it."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self._last = 0.0

    def __call__(self, text: str) -> None:
        if text.startswith("window "):
            if self.tty:
                self.stream.write("\r\033[K" + text)
            elif time.monotonic() - self._last >= 10.0:
                self._last = time.monotonic()
                self.stream.write(text + "\n")
        else:
            self.stream.write(("\r\033[K" if self.tty else "") + text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def quiet_vehicles() -> None:
    """Fifty autopilots each say `PreArm: Need Position Estimate` while they boot: kept out
    of the progress (each service keeps its vehicle's texts in its events)."""
    import logging

    for name in ("adsb_bridge.autopilot", "adsb_bridge.service", "adsb_bridge.readiness",
                 "adsb_bridge.commands"):
        lg = logging.getLogger(name)
        if lg.getEffectiveLevel() >= logging.WARNING:
            lg.setLevel(logging.ERROR)


def run_fleet(opts: FleetOptions, stream: TextIO | None = None
              ) -> tuple[list[FleetRecord], list[RunStats], Path]:
    """Every run the options ask for (window on, then off), and report.json."""
    progress = Progress(stream)
    quiet_vehicles()
    scn = build_scenario(opts.uavs, opts.seed, launch_window_s=opts.launch_window_s)
    records, stats, held, events = [], [], [], []
    for window in opts.windows:
        run = FleetRun(scn, opts, window, progress)
        records.append(run.run())
        stats.append(run.stats)
        held.append(run.plan_counts_max)
        events.append(run.events)
        progress.end()
        st = run.stats
        shares = ", ".join(f"{m} {q.decoded_share:.1%}"
                           for m, q in run.record.squitters.items())
        progress(f"run (window {'on' if window else 'off'}): {st.sim_s:.0f} sim s in "
                 f"{st.wall_s:.0f} s wall (sim/wall {st.sim_s / max(st.wall_s, 1e-9):.2f}, "
                 f"CPU {st.cpu_s:.0f} s), squitters decoded {shares}, min separation "
                 f"{run.record.min_separation_m:.1f} m, {len(run.record.conflicts)} "
                 f"conflicts, RSS {st.rss_start_mib:.0f} -> {st.rss_end_mib:.0f} MiB")
        if st.interrupted:
            break
    config = {**asdict(opts), "pairs": [[p.start_m, p.goal_m] for p in scn.pairs],
              "stats": stats, "plan_counts_max": held, "events": events}
    path = write_outputs(opts.out_dir, records, config, scn.airspace)
    progress(f"report -> {path}")
    return records, stats, path
