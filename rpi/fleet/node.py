"""One UAV of the fleet: a simulated vehicle and the bridge service that flies it.

The vehicle (mavlink_bridge.sim.vehicle.SimVehicle, strict ArduPilot-like boot) listens on a
loopback TCP port; the service (rpi.service.Service, unchanged in what it decides) connects to
it over MAVLink, plans with SSP + PSO-RRT, uploads, arms, starts, re-routes on each cell entry
and updates the mission in flight, as on a real UAV's Pi. What differs is only its edges:
its ADS-B IN is what the fleet's channel decoded for it (`PushedFrames`), its ADS-B OUT goes to
the fleet's channel (`ownship_sink`), its clock is the fleet's sim clock, and the ground
station's broadcast reaches it on its own loopback UDP port. Each service runs its own loop in
its own thread, as each UAV has its own computer: one UAV's planning never stops another's
ADS-B OUT.
"""

from __future__ import annotations

import socket
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from adsb.encode.schedule import ScheduledFrame
from mavlink_bridge.geo import enu_to_geodetic
from mavlink_bridge.sim.vehicle import SimVehicle
from rpi.adsb_in import PushedFrames
from rpi.config import BridgeConfig, parse_config
from rpi.fleet.scenario import ORIGIN, FleetScenario
from rpi.service import Service

SPEED_M_S = 5.0  # the paper's fleet speed
TELEMETRY_HZ = 5.0  # GLOBAL_POSITION_INT (sim Hz): the states ADS-B OUT is encoded from
# What the service reads of its vehicle (MISSION_CURRENT for progress; the 1 Hz streams its
# readiness checks use); ATTITUDE (10 Hz) and VFR_HUD nothing reads: off, for 50 vehicles.
STREAMS_HZ = {"GLOBAL_POSITION_INT": TELEMETRY_HZ, "MISSION_CURRENT": 4.0, "ATTITUDE": 0.0,
              "VFR_HUD": 0.0, "GPS_RAW_INT": 1.0}
SERVICE_TICK_S = 0.1  # wall seconds between passes of each service's loop (its default 0.05)
# The vehicle's simulation step in wall seconds: 10 Hz (its default is 50 Hz; fifty vehicles at
# 50 Hz take 1.7 cores here, at 10 Hz 0.45) moves a 5 m/s vehicle 0.5 m a step at real time.
# Faster than real time, the step is kept within half a sim second (2.5 m).
VEHICLE_TICK_S = 0.1
MAX_VEHICLE_STEP_S = 0.5
# Traffic forwarded to the vehicle: what is within this of it (two UAVs closing at 10 m/s
# are 200 m apart 20 s before they meet, the warning horizon), not the whole fleet.
FORWARD_RADIUS_M = 300.0
# Each vehicle's ADS-B avoidance (ArduPilot's AVD_* parameters, mavlink_bridge.sim.avoidance),
# at UAV scale: a threat is traffic coming within 10 m horizontally and 10 m vertically in the
# next 10 s (25 ft altitude steps make a closer vertical limit unreliable); the vehicle moves
# aside (3: horizontally, away from the threat's course) and takes AUTO back once it is
# clear (3: if it was flying AUTO; else it holds in AVOID_ADSB, and a UAV that was holding
# for an update is resumed by its service). Warnings (reports only) at 20 m / 20 s.
AVOIDANCE_PARAMS = {"ADSB_TYPE": 1, "AVD_ENABLE": 1, "AVD_F_ACTION": 3, "AVD_F_RCVRY": 3,
                    "AVD_OBS_MAX": 100, "AVD_F_TIME": 10, "AVD_F_DIST_XY": 10,
                    "AVD_F_DIST_Z": 10, "AVD_W_TIME": 20, "AVD_W_DIST_XY": 20,
                    "AVD_W_DIST_Z": 20, "ADSB_LIST_RADIUS": FORWARD_RADIUS_M}
# ArduCopter runs its avoidance at 10 Hz; fifty vehicles on one interpreter run it at 4 Hz
# (a 5 m/s vehicle moves 1.25 m between updates; the traffic it rates changes at 1 Hz).
VEHICLE_AVOID_PERIOD_S = 0.25


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def node_config(scn: FleetScenario, k: int, *, seed: int, vehicle_port: int,
                broadcast_port: int | None, window: bool, plan_after_s: float,
                avoid: bool = True) -> BridgeConfig:
    """The service configuration of UAV k, as a TOML document would give it."""
    a = scn.airspace
    doc: dict[str, Any] = {
        "seed": seed * 1000 + k,
        "airspace": {"origin_lat_deg": ORIGIN.lat_deg, "origin_lon_deg": ORIGIN.lon_deg,
                     "origin_alt_m": ORIGIN.alt_m, "size_m": list(a.bounds.size_m),
                     "cells": list(a.cells)},
        # Not opened: the fleet's channel pushes the frames (PushedFrames).
        "radio": {"source": "beast"},
        # The traffic it decoded (or the ground station relayed) goes to the vehicle as
        # ADSB_VEHICLE, for the autopilot's own avoidance (AVOIDANCE_PARAMS).
        "mavlink": {"connection": f"tcp:127.0.0.1:{vehicle_port}", "timeout_s": 5.0,
                    "forward_adsb": avoid, "forward_radius_m": FORWARD_RADIUS_M},
        # Other UAVs are counted per cell (SSP's k2) and left to that avoidance, not
        # planned around as sudden obstacles.
        "traffic": {"uav_obstacles": False},
        "outputs": {"avr_port": 0, "beast_port": 0, "sbs_port": 0, "json_port": 0,
                    "map": False},
        # The frames go to the fleet's channel (Service's ownship_sink), not to a sink.
        "ownship": {"icao": f"{scn.icaos[k]:06X}", "callsign": f"FLT{k:03d}", "sink": "none"},
        "mission": {"start_m": [float(v) for v in scn.starts_m[k]],
                    "goal_m": [float(v) for v in scn.goals_m[k]], "autostart": True,
                    "plan_after_s": plan_after_s, "window": window},
        "status": {"interval_s": 60.0},
        # Its own lane through the faces its set's route crosses (scenario.lane_of).
        "planner": {"lane_right_m": scn.lanes_m[k][0], "lane_up_m": scn.lanes_m[k][1]},
    }
    if broadcast_port is not None:
        doc["broadcast"] = {"listen": f"udp:127.0.0.1:{broadcast_port}"}
    return parse_config(doc)


class UavNode:
    """UAV k: start() boots its vehicle and its service; state and truth read from the loop."""

    def __init__(self, scn: FleetScenario, k: int, *, seed: int, clock: Callable[[], float],
                 speedup: float, window: bool, listen_broadcast: bool,
                 on_frame: Callable[[int, ScheduledFrame], None],
                 plan_after_s: float = 2.0, avoid: bool = True) -> None:
        self.k = k
        self.icao = scn.icaos[k]
        home = np.array([scn.starts_m[k][0], scn.starts_m[k][1], 0.0])  # the pad under the start
        lat, lon, alt = enu_to_geodetic(home, ORIGIN)[0]
        tick_s = min(VEHICLE_TICK_S, MAX_VEHICLE_STEP_S / speedup)
        # TELEMETRY_HZ in sim time (as fast as the vehicle steps, faster than real time).
        rates = {**STREAMS_HZ, "GLOBAL_POSITION_INT": min(TELEMETRY_HZ * speedup, 1 / tick_s)}
        params: dict[str, float] = ({**AVOIDANCE_PARAMS, "ADSB_ICAO_ID": self.icao} if avoid
                                    else {})
        self.vehicle = SimVehicle("tcpin:127.0.0.1:0", float(lat), float(lon), float(alt),
                                  speedup, speed_m_s=SPEED_M_S, tick_s=tick_s, rates_hz=rates,
                                  params=params, avoid_period_s=VEHICLE_AVOID_PERIOD_S)
        self.avoid = avoid
        self.broadcast_port = free_udp_port() if listen_broadcast else None
        self._scn, self._seed, self._window = scn, seed, window
        self._plan_after_s = plan_after_s
        self._clock = clock
        self._on_frame = on_frame
        self.events: deque[str] = deque(maxlen=200)
        self.service: Service | None = None
        self.adsb_in: PushedFrames | None = None
        self._thread: threading.Thread | None = None
        self.error: str | None = None
        self.uploads_seen = 0
        self.started_at_s = 0.0  # fleet sim time of start()

    def time_kept(self) -> tuple[float, float]:
        """(fleet sim seconds since start, the vehicle's own sim seconds since its boot): the
        vehicle steps by wall time x speedup but at most 0.5 wall s at once, so a vehicle
        starved of CPU falls behind the fleet's clock, and this shows by how much."""
        return self._clock() - self.started_at_s, self.vehicle.state.t_s

    def start(self, devnull: Any) -> None:
        self.vehicle.start()
        self.started_at_s = self._clock()
        cfg = node_config(self._scn, self.k, seed=self._seed,
                          vehicle_port=self.vehicle.address[1],
                          broadcast_port=self.broadcast_port, window=self._window,
                          plan_after_s=self._plan_after_s, avoid=self.avoid)
        self.adsb_in = PushedFrames(cfg.radio)
        k = self.k
        self.service = Service(cfg, static=list(self._scn.airspace.static),
                               status_stream=devnull, tty=False, exit_when_done=True,
                               on_event=self.events.append, clock=self._clock,
                               adsb_in=self.adsb_in,
                               ownship_sink=lambda f: self._on_frame(k, f))
        self.service.tick_s = SERVICE_TICK_S
        self._thread = threading.Thread(target=self._run, name=f"uav-{k}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        assert self.service is not None
        try:
            self.service.start()
            self.service.run()
        except Exception as e:  # reported in the run's record, the fleet flies on
            self.error = f"{type(e).__name__}: {e}"
            self.events.append(f"service stopped: {self.error}")

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def done(self) -> bool:
        """Its service finished: mission complete, or no route (its events say which)."""
        return self._thread is not None and not self._thread.is_alive()

    def stop(self) -> None:
        stop_nodes([self])


def stop_nodes(nodes: list[UavNode]) -> None:
    """Stop services and vehicles, all asked at once (each service finishes its step)."""
    for n in nodes:
        if n.service is not None:
            n.service.stop()
        n.vehicle.request_stop()
    for n in nodes:
        if n._thread is not None:
            n._thread.join(timeout=10)
        n.vehicle.stop()


def vehicle_positions_m(nodes: list[UavNode | None]) -> tuple[np.ndarray, np.ndarray]:
    """The true ENU positions of the nodes' vehicles (NaN rows for None) and which of them are
    in the air (armed and off the ground)."""
    from mavlink_bridge.geo import geodetic_to_enu

    n = len(nodes)
    lla = np.full((n, 3), np.nan)
    airborne = np.zeros(n, bool)
    for i, node in enumerate(nodes):
        if node is None:
            continue
        s = node.vehicle.state
        lla[i] = (s.lat_deg, s.lon_deg, s.alt_m)
        airborne[i] = bool(s.armed and s.rel_alt_m > 0.2)
    pos = np.full((n, 3), np.nan)
    have = ~np.isnan(lla).any(axis=1)
    if have.any():
        pos[have] = geodetic_to_enu(lla[have], ORIGIN)
    return pos, airborne
