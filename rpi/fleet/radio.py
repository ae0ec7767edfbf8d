"""The fleet's radio side: every UAV's ADS-B OUT onto the shared channel, and the receivers.

Transmitters: each service's own-ship frames (its DO-260B schedule of its own telemetry) come
in from its sink thread; each becomes a `Burst` at the vehicle's true position at the frame's
send time (interpolated from the positions the fleet samples), with the UAV's carrier offset
and a random phase. Receivers: the ground station's antenna (GROUND_M) and, onboard, one on
each UAV that moves with it and is blanked while its own transmitter sends
(adsb.channel.Receiver renders the stretches with signal as cu8 I/Q and demodulates them).
"""

from __future__ import annotations

import bisect
import math
import random
import socket
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from adsb.channel import Burst
from adsb.decode.track import TrafficTable
from adsb.encode.schedule import ScheduledFrame
from adsb.types import Frame
from mavlink_bridge.geo import geodetic_to_enu
from planner.airspace import Airspace
from rpi.broadcast import encode_broadcast, relay_of
from rpi.fleet.channel_worker import GROUND
from rpi.fleet.node import FORWARD_RADIUS_M
from rpi.fleet.scenario import GROUND_M, ORIGIN, FleetScenario
from rpi.view import aircraft_enu, uav_counts

RELAY_MAX_AGE_S = 10.0  # the ground station relays positions at most this old
RELAY_PER_DATAGRAM = 200  # aircraft per broadcast datagram (~150 bytes each)
# Each UAV is relayed the traffic within this of where the ground station last saw it (as
# TIS-B serves a volume around each client): its service forwards what is within
# FORWARD_RADIUS_M of the vehicle, and 100 m more covers 10 s of closing at 10 m/s and a
# picture some seconds old. Fifty services each parsed the whole picture once a second.
RELAY_RADIUS_M = FORWARD_RADIUS_M + 100.0


class Tracks:
    """The recent true positions of every UAV, sampled by the fleet loop.

    Plain Python (bisect, floats), not numpy: the loop runs among some 250 threads, and each
    numpy call releases the GIL and waits to get it back (with 250 bursts a second, the
    per-burst lookups stalled the loop for tens of seconds at 40 UAVs)."""

    def __init__(self, n: int, history_s: float = 5.0) -> None:
        self.history_s = history_s  # true positions kept per UAV, to place its bursts
        self._t: list[deque[float]] = [deque() for _ in range(n)]
        self._p: list[deque[tuple[float, float, float]]] = [deque() for _ in range(n)]

    def add(self, t_s: float, pos_m: np.ndarray) -> None:
        for i, row in enumerate(pos_m.tolist()):
            if row[0] != row[0]:  # NaN: not sampled
                continue
            self._t[i].append(t_s)
            self._p[i].append((row[0], row[1], row[2]))
            while self._t[i] and self._t[i][0] < t_s - self.history_s:
                self._t[i].popleft()
                self._p[i].popleft()

    def at(self, i: int, t_s: float) -> tuple[float, float, float] | None:
        """UAV i's position at t_s (interpolated; held at the ends), None before any sample."""
        ts, ps = self._t[i], self._p[i]
        if not ts:
            return None
        if t_s <= ts[0]:
            return ps[0]
        if t_s >= ts[-1]:
            return ps[-1]
        k = bisect.bisect_right(ts, t_s)  # ts[k - 1] <= t_s < ts[k]
        t0, t1 = ts[k - 1], ts[k]
        a = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
        p0, p1 = ps[k - 1], ps[k]
        return (p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]),
                p0[2] + a * (p1[2] - p0[2]))


@dataclass
class Transmitters:
    """Frames handed over by the services' sink threads, turned into bursts by the loop."""

    scn: FleetScenario
    rng: np.random.Generator
    inbox: deque[tuple[int, ScheduledFrame]] = field(default_factory=deque)
    sent: int = 0
    late: int = 0  # frames that came after the channel had already been decoded past them

    def __post_init__(self) -> None:
        self._offsets = [float(v) for v in self.scn.offsets_hz]
        self._phase = random.Random(int(self.rng.integers(2**63)))  # per-burst carrier phase

    def put(self, k: int, f: ScheduledFrame) -> None:
        """From any thread (deque.append is atomic)."""
        self.inbox.append((k, f))

    def bursts(self, tracks: Tracks, horizon_s: float) -> list[Burst]:
        """Every frame handed over so far, as bursts in time order."""
        out = []
        while self.inbox:
            k, f = self.inbox.popleft()
            p = tracks.at(k, f.t_s)
            if p is None:
                continue  # no position yet: the vehicle was not sampled (cannot happen late)
            if f.t_s < horizon_s:
                self.late += 1
            self.sent += 1
            out.append(Burst(f.t_s, f.data, f.icao, p, self._offsets[k],
                             2.0 * math.pi * self._phase.random()))
        out.sort(key=lambda b: b.t_s)
        return out


class Antenna:
    """One receiver on the channel (its Receiver lives in the channel's process,
    rpi.fleet.channel_worker) and the traffic table its frames feed."""

    def __init__(self, key: int, pos_m: np.ndarray | tuple[float, float, float],
                 own_icao: int | None = None) -> None:
        self.key = key
        self.pos_m = (float(pos_m[0]), float(pos_m[1]), float(pos_m[2]))
        self.own_icao = own_icao
        self.table = TrafficTable(ORIGIN.lat_deg, ORIGIN.lon_deg)
        self._last_expire = -np.inf

    def take(self, frames: list[Frame], until_s: float) -> None:
        """The frames decoded up to until_s: into the table, which drops what went silent."""
        for f in frames:
            self.table.update(f)
        if until_s - self._last_expire >= 1.0:
            self._last_expire = until_s
            self.table.expire(until_s)


class GroundStation:
    """The ground receiver: decodes the channel, counts UAVs per cell, broadcasts the counts
    to every UAV's broadcast port (rpi.broadcast's datagram over loopback UDP)."""

    def __init__(self, airspace: Airspace) -> None:
        self.antenna = Antenna(GROUND, GROUND_M)
        self.airspace = airspace
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0

    def counts(self) -> np.ndarray:
        """UAVs per cell from the decoded positions (what it broadcasts)."""
        return uav_counts(self.antenna.table.aircraft(), ORIGIN, self.airspace)

    def broadcast(self, ports: list[tuple[int, int]], now_s: float,
                  relay: bool = False) -> np.ndarray:
        """Send the counts to every (port, ICAO of the UAV there); with relay, the traffic it
        decoded too (positions under RELAY_MAX_AGE_S old, RELAY_PER_DATAGRAM a datagram),
        to each UAV what is within RELAY_RADIUS_M of it (all of it to a UAV it has not
        located)."""
        c = self.counts()
        # Every cell, zeros too: a receiver keeps the last count it got for a cell.
        counts = encode_broadcast(uav_counts={str(i + 1): int(v) for i, v in enumerate(c)})
        reports = [r for r in (relay_of(ac, now_s) for ac in self.antenna.table.aircraft())
                   if r is not None and r.age_s <= RELAY_MAX_AGE_S] if relay else []
        where = {r.icao: i for i, r in enumerate(reports)}
        enu = (geodetic_to_enu([[r.lat_deg, r.lon_deg, r.alt_m] for r in reports], ORIGIN)
               if reports else np.zeros((0, 3)))
        for port, icao in ports:
            payloads = [counts]
            if reports:
                k = where.get(icao)
                near = (reports if k is None else
                        [reports[j] for j in np.flatnonzero(
                            np.hypot(*(enu[:, :2] - enu[k, :2]).T) <= RELAY_RADIUS_M)])
                payloads += [encode_broadcast(traffic=near[i:i + RELAY_PER_DATAGRAM])
                             for i in range(0, len(near), RELAY_PER_DATAGRAM)]
            for payload in payloads:
                self.sock.sendto(payload, ("127.0.0.1", port))
                self.sent += 1
        return c

    def close(self) -> None:
        self.sock.close()


def picture_errors_m(table: TrafficTable, truth_m: np.ndarray, icaos: list[int],
                     own: int | None = None) -> list[float]:
    """Horizontal error of each position in the table against the truth (UAVs flying only)."""
    index = {c: i for i, c in enumerate(icaos)}
    out = []
    for ac in table.aircraft():
        i = index.get(ac.icao)
        if i is None or i == own or np.isnan(truth_m[i]).any():
            continue
        p = aircraft_enu(ac, ORIGIN)
        if p is not None:
            out.append(float(np.linalg.norm(p[:2] - truth_m[i, :2])))
    return out
