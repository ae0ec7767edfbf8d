"""How many ADS-B-equipped UAVs can share 1090 MHz before they lose sight of each other?

N UAVs fly the paper's Table 3 airspace (1000x1000x250 m) at 5 m/s on straight legs that
bounce off its walls, each with its own ICAO address, its ADS-B OUT at DO-260B rates from its
own state (adsb.encode.schedule: position and velocity every 0.4-0.6 s, identification every
5 s, operational status every 2.5 s), 1 W, its own carrier offset (+-100 kHz) and phase. Every
burst goes onto one shared channel (adsb.channel): at each receiver, at its free-space level
and propagation delay, summed with the others (overlaps garble), in receiver noise, quantised
to cu8 at 2.4 Msps and decoded by our demodulator, then into a traffic table (pyModeS fields,
CPR pairs) as the service has it.

Receivers: `ground`, one antenna 10 m up, 200 m south of the airspace; `onboard`, the antennas of
--onboard UAVs drawn at random (each blanked while its own transmitter sends).

Per point it prints, for each receiver mode: the share of squitters decoded (of those sent by
the others); the traffic picture's staleness (the age of the newest position of each other UAV,
sampled every second after a 3 s warm-up: median and 95th percentile, a UAV never located
counting as the whole run); the share of UAVs with a position under 2 s old; and the median
position error of the picture against the truth at that instant. Then peak RSS. The figure goes
to --png (default docs/figures/fleet_capacity.png).

Run alone: .venv/bin/python benchmarks/fleet_capacity.py [--uavs 10,50,200,500,1000]
[--duration-s 20] [--onboard 8] [--seed 1] [--png PATH]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adsb.channel import Burst, Receiver
from adsb.decode.track import TrafficTable
from adsb.encode.schedule import schedule
from adsb.types import OwnState
from adsb.units import M_PER_FT, MPS_PER_KT
from mavlink_bridge.geo import enu_to_geodetic, geodetic_to_enu
from rpi.fleet.node import SPEED_M_S
from rpi.fleet.scenario import CARRIER_SPREAD_HZ, GROUND_M, ORIGIN

ROOT = Path(__file__).resolve().parents[1]
SIZE_M = np.array([1000.0, 1000.0, 250.0])
WARMUP_S = 3.0
FRESH_S = 2.0


@dataclass
class Fleet:
    """N UAVs on straight legs at 5 m/s that bounce off the airspace's walls."""

    pos_m: np.ndarray  # (N, 3) at t_s
    vel_m_s: np.ndarray
    icao: np.ndarray
    offset_hz: np.ndarray
    t_s: float = 0.0

    @classmethod
    def random(cls, n: int, rng: np.random.Generator) -> Fleet:
        pos = rng.uniform([0, 0, 20], [SIZE_M[0], SIZE_M[1], 230], (n, 3))
        heading = rng.uniform(0, 2 * np.pi, n)
        vel = SPEED_M_S * np.column_stack([np.sin(heading), np.cos(heading), np.zeros(n)])
        icao = rng.choice(np.arange(0xA00000, 0xAFFFFF), n, replace=False)
        return cls(pos, vel, icao, rng.uniform(-CARRIER_SPREAD_HZ, CARRIER_SPREAD_HZ, n))

    def at(self, t_s: float) -> np.ndarray:
        """Positions at t_s (>= the current time), bouncing off the walls."""
        p = self.pos_m + self.vel_m_s * (t_s - self.t_s)
        lo, hi = np.array([0, 0, 0.0]), SIZE_M
        span = hi - lo
        q = np.mod(p - lo, 2 * span)
        return lo + np.where(q > span, 2 * span - q, q)

    def states(self, t_s: float) -> list[OwnState]:
        p = self.at(t_s)
        lla = enu_to_geodetic(p, ORIGIN)
        p2 = self.at(t_s + 0.01)
        v = (p2 - p) / 0.01
        track = np.degrees(np.arctan2(v[:, 0], v[:, 1])) % 360
        return [OwnState(icao=int(self.icao[i]), t_s=t_s, lat_deg=float(lla[i, 0]),
                         lon_deg=float(lla[i, 1]), alt_ft=float(lla[i, 2] / M_PER_FT),
                         gs_kt=SPEED_M_S / MPS_PER_KT, track_deg=float(track[i]), vr_fpm=0.0,
                         callsign=f"U{i:05d}", alt_geom_ft=float(lla[i, 2] / M_PER_FT))
                for i in range(len(p))]


@dataclass
class Picture:
    """One receiver's traffic table and what was sampled of it."""

    rx: Receiver
    table: TrafficTable
    own: int | None  # the UAV index carrying it, or None for the ground station
    ages_s: list[float] = field(default_factory=list)
    errors_m: list[float] = field(default_factory=list)
    decoded: int = 0


def _sample(pic: Picture, fleet: Fleet, now_s: float, run_s: float) -> None:
    truth = fleet.at(now_s)
    for i, icao in enumerate(fleet.icao):
        if pic.own == i:
            continue
        ac = pic.table.get(int(icao))
        if ac is None or ac.last_pos_s is None or ac.lat_deg is None:
            pic.ages_s.append(run_s)
            continue
        pic.ages_s.append(now_s - ac.last_pos_s)
        alt_m = (ac.alt_geom_ft or ac.alt_baro_ft or 0.0) * M_PER_FT
        enu = geodetic_to_enu([ac.lat_deg, ac.lon_deg, alt_m], ORIGIN)[0]
        pic.errors_m.append(float(np.linalg.norm(enu[:2] - truth[i, :2])))


def run_point(n: int, duration_s: float, onboard: int, seed: int) -> dict[str, dict[str, float]]:
    """One fleet size: every receiver over the whole run."""
    rng = np.random.default_rng([seed, n])
    fleet = Fleet.random(n, rng)
    # Each UAV's states every 0.5 s (more often than any squitter): the scheduler holds one
    # until the next of the same UAV.
    states = [s for t in np.arange(0.0, duration_s + 0.5, 0.5) for s in fleet.states(float(t))]
    frames = list(schedule(states, np.random.default_rng([seed, n, 1]), hold_s=1.0))
    by_icao = {int(c): i for i, c in enumerate(fleet.icao)}
    phase = rng.uniform(0, 2 * np.pi, len(frames))
    t_all = np.array([f.t_s for f in frames])
    idx = np.array([by_icao[f.icao] for f in frames])
    pos_all = np.empty((len(frames), 3))
    for k in range(n):  # every frame from where its UAV is when it is sent
        sel = idx == k
        one = Fleet(fleet.pos_m[k:k + 1], fleet.vel_m_s[k:k + 1], fleet.icao[k:k + 1],
                    fleet.offset_hz[k:k + 1])
        pos_all[sel] = [one.at(float(t))[0] for t in t_all[sel]]
    bursts = [Burst(f.t_s, f.data, f.icao, tuple(pos_all[j]), float(fleet.offset_hz[idx[j]]),
                    float(phase[j])) for j, f in enumerate(frames)]
    carriers = rng.choice(n, min(onboard, n), replace=False)
    pics = {"ground": [Picture(Receiver(GROUND_M, np.random.default_rng([seed, n, 2])),
                               TrafficTable(ORIGIN.lat_deg, ORIGIN.lon_deg), None)],
            "onboard": [Picture(Receiver(fleet.at(0.0)[int(c)], np.random.default_rng(
                [seed, n, 3, int(c)]), own_icao=int(fleet.icao[c])),
                TrafficTable(ORIGIN.lat_deg, ORIGIN.lon_deg), int(c)) for c in carriers]}
    sent = {(b.data, round(b.t_s, 6)) for b in bursts}
    j = 0
    for t1 in np.arange(1.0, duration_s + 1.0, 1.0):
        batch = []
        while j < len(bursts) and bursts[j].t_s < t1:
            batch.append(bursts[j])
            j += 1
        for mode in pics.values():
            for pic in mode:
                if pic.own is not None:
                    pic.rx.pos_m = fleet.at(float(t1) - 0.5)[pic.own]
                got = pic.rx.receive(batch, float(t1))
                pic.decoded += len(got)
                for f in got:
                    pic.table.update(f)
                if t1 >= WARMUP_S:
                    _sample(pic, fleet, float(t1), duration_s)
    out: dict[str, dict[str, float]] = {}
    for mode, group in pics.items():
        heard = sum(p.rx.stats.bursts for p in group)
        decoded = sum(p.rx.stats.frames for p in group)
        ages = np.concatenate([p.ages_s for p in group])
        errs = np.concatenate([p.errors_m for p in group]) if any(p.errors_m for p in group) \
            else np.array([np.nan])
        out[mode] = {"decoded_share": decoded / max(heard, 1), "bursts": float(heard),
                     "blanked": float(sum(p.rx.stats.blanked for p in group)),
                     "age_median_s": float(np.median(ages)),
                     "age_p95_s": float(np.percentile(ages, 95)),
                     "fresh_share": float(np.mean(ages < FRESH_S)),
                     "error_median_m": float(np.nanmedian(errs)),
                     "occupancy": float(len(bursts) * 120e-6 / duration_s),
                     "false": float(sum(p.decoded for p in group) - decoded)}
    assert len(sent) == len(bursts)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", default="10,50,200,500,1000")
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--onboard", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "figures" / "fleet_capacity.png")
    args = ap.parse_args(argv)
    sizes = [int(v) for v in args.uavs.split(",")]
    results = {}
    print(f"{'UAVs':>5} {'mode':8} {'occupancy':>9} {'decoded':>8} {'age med':>8} "
          f"{'age p95':>8} {'<2 s':>6} {'err med':>8} {'wall':>6}")
    for n in sizes:
        t = time.perf_counter()
        res = run_point(n, args.duration_s, args.onboard, args.seed)
        wall = time.perf_counter() - t
        results[n] = res
        for mode, r in res.items():
            print(f"{n:5d} {mode:8} {r['occupancy']:9.1%} {r['decoded_share']:8.1%} "
                  f"{r['age_median_s']:7.2f}s {r['age_p95_s']:7.2f}s {r['fresh_share']:6.1%} "
                  f"{r['error_median_m']:7.1f}m {wall:5.0f}s", flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak:.0f} MiB")
    from rpi.plots import plot_fleet_capacity

    plot_fleet_capacity(args.png, results, args.duration_s)
    print(f"figure -> {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
