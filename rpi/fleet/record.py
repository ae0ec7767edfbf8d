"""What a fleet run records, sampled in sim time, for the report and its figures.

The runner fills a `FleetRecord` (one per run: one receiver set-up, window on or off); the
report (`rpi.fleet.report`) and the plots (`rpi.plots`) read it. Memory grows with the number
of UAVs times the samples taken (1 Hz by default), never with the I/Q rendered.

Positions are local ENU metres of the run's airspace; rows of UAVs that are not flying
(not yet taken off, or landed) are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Conflict:
    """Two UAVs closer than the margin at one sample."""

    t_s: float
    uav_a: int
    uav_b: int
    distance_m: float
    where_m: tuple[float, float, float] = (float("nan"),) * 3  # midway between the two


@dataclass
class UavTrack:
    """One UAV's plans and flight."""

    icao: int
    start_m: np.ndarray
    goal_m: np.ndarray
    takeoff_s: float
    planned_m: np.ndarray | None = None  # (k, 3) the route uploaded first
    # (t_s, (k, 3)) each in-flight update
    replans: list[tuple[float, np.ndarray]] = field(default_factory=list)
    flown_t_s: list[float] = field(default_factory=list)
    flown_m: list[tuple[float, float, float]] = field(default_factory=list)
    landed_s: float | None = None
    avoidance_manoeuvres: int = 0  # ADS-B avoidance actions its vehicle took (AVOID_ADSB)
    traffic_reports: int = 0  # ADSB_VEHICLE messages its vehicle received from its service
    traffic_heard: set[int] = field(default_factory=set)  # the addresses its vehicle kept
    # (fleet t_s, mode, by its ADS-B avoidance) of each of its vehicle's mode changes
    modes: list[tuple[float, str, bool]] = field(default_factory=list)
    # (fleet t_s, sim s it took) of each in-flight update (the vehicle holds meanwhile)
    updates_s: list[tuple[float, float]] = field(default_factory=list)


class ErrorPool:
    """Every picture error of a run, pooled in log-spaced bins (1 cm to 100 km, 2.3 % wide),
    so the run's median and 95th percentile need no list that grows with the run."""

    EDGES_M = np.geomspace(0.01, 1e5, 701)

    def __init__(self) -> None:
        # bin 0: under 1 cm; bin k: EDGES_M[k-1]..EDGES_M[k]; the last: over 100 km
        self.counts = np.zeros(len(self.EDGES_M) + 1, dtype=np.int64)

    @property
    def n(self) -> int:
        return int(self.counts.sum())

    def add(self, errors_m: np.ndarray) -> None:
        e = np.asarray(errors_m, float).ravel()
        e = e[np.isfinite(e)]
        if e.size:
            self.counts += np.bincount(np.searchsorted(self.EDGES_M, e, side="right"),
                                       minlength=len(self.counts))

    def quantile(self, q: float) -> float:
        """The q-quantile (0..1), interpolated in its bin (geometrically); NaN when empty."""
        n = self.n
        if n == 0:
            return float("nan")
        cum = np.cumsum(self.counts)
        k = int(np.searchsorted(cum, q * n, side="left"))
        k = min(k, len(self.counts) - 1)
        if k == 0:
            return float(self.EDGES_M[0])
        if k == len(self.counts) - 1:
            return float(self.EDGES_M[-1])
        lo, hi = self.EDGES_M[k - 1], self.EDGES_M[k]
        before = cum[k - 1]
        frac = (q * n - before) / self.counts[k] if self.counts[k] else 0.0
        return float(lo * (hi / lo) ** min(max(frac, 0.0), 1.0))


@dataclass
class Squitters:
    """One receiver mode's tally: squitters that reached its antennas, and those decoded."""

    heard: int = 0
    decoded: int = 0

    @property
    def decoded_share(self) -> float:
        return self.decoded / self.heard if self.heard else float("nan")


class FleetRecord:
    """Samples of one run. `tick` once a sample interval, `planned`/`landed` as they happen."""

    def __init__(self, *, icaos: list[int], starts_m: np.ndarray, goals_m: np.ndarray,
                 takeoffs_s: np.ndarray, n_cells: int, margin_m: float, window: bool,
                 modes: tuple[str, ...]) -> None:
        if not (len(icaos) == len(starts_m) == len(goals_m) == len(takeoffs_s)):
            raise ValueError("icaos, starts_m, goals_m, takeoffs_s: need one entry per UAV")
        self.n_cells = n_cells
        self.margin_m = margin_m
        self.window = window
        self.modes = modes
        self.uavs = [UavTrack(int(c), np.asarray(s, float), np.asarray(g, float), float(t))
                     for c, s, g, t in zip(icaos, starts_m, goals_m, takeoffs_s, strict=True)]
        self.t_s: list[float] = []
        self.true_max: list[int] = []  # max UAVs in any cell, from the true positions
        self.decoded_max: dict[str, list[float]] = {m: [] for m in modes}
        self.picture_error_m: dict[str, list[float]] = {m: [] for m in modes}  # medians per tick
        self.squitters: dict[str, Squitters] = {m: Squitters() for m in modes}
        self.min_separation_m = float("inf")
        self.min_separation_at: tuple[float, int, int] | None = None
        self.conflicts: list[Conflict] = []
        self.wall_s = 0.0  # set by the runner at the end
        self.sim_s = 0.0
        # Sim seconds per wall second the fleet's clock ran at, and the share of it the
        # vehicles kept (their own sim time over the fleet's, summed over the UAVs).
        self.speedup = 1.0
        self.vehicle_time_kept = float("nan")
        # Added for the report (all optional for the runner; filled by the methods below).
        self.cpu_s = float("nan")  # user+sys of the run, when the runner measures it
        # Most UAVs seen at once in each cell over the run (Fig. 13), truth and decoded.
        self.true_max_per_cell = np.zeros(n_cells)
        self.decoded_max_per_cell: dict[str, np.ndarray] = {m: np.zeros(n_cells) for m in modes}
        self.airborne: list[int] = []  # UAVs flying at each tick
        self.picture_error_p95_m: dict[str, list[float]] = {m: [] for m in modes}
        self.picture_error_pool: dict[str, ErrorPool] = {m: ErrorPool() for m in modes}
        # (t_s, heard, decoded) cumulative, from `tally`
        self.squitter_t: dict[str, list[tuple[float, int, int]]] = {m: [] for m in modes}
        self.rss_t: list[tuple[float, float]] = []  # (t_s, rss_mib), from `memory`
        # The closest pair at each tick, over every separation check since the one before
        # (NaN: fewer than two flying).
        self.separation_t_m: list[float] = []
        self._closest_since_tick_m = float("inf")

    def planned(self, uav: int, t_s: float, waypoints_m: np.ndarray, *, replan: bool) -> None:
        """A route uploaded: the first one, or an in-flight update."""
        wp = np.array(waypoints_m, float)
        if replan:
            self.uavs[uav].replans.append((t_s, wp))
        else:
            self.uavs[uav].planned_m = wp

    def landed(self, uav: int, t_s: float) -> None:
        if self.uavs[uav].landed_s is None:
            self.uavs[uav].landed_s = t_s

    def tick(self, t_s: float, *, true_pos_m: np.ndarray, true_counts: np.ndarray,
             decoded_counts: dict[str, np.ndarray], picture_errors_m: dict[str, np.ndarray]
             ) -> None:
        """One sample.

        true_pos_m: (N, 3), NaN rows for UAVs not flying. true_counts: (n_cells,) UAVs in each
        cell from the truth. decoded_counts[mode]: the counts the UAVs plan with, (n_cells,)
        for `ground` (the broadcast) or (N, n_cells) for `onboard` (each UAV's own picture;
        NaN rows for UAVs not flying). picture_errors_m[mode]: the horizontal errors of every
        position in that mode's pictures against the truth at t_s.
        """
        self.t_s.append(t_s)
        self.true_max.append(int(np.max(true_counts)) if len(true_counts) else 0)
        self._cell_max(self.true_max_per_cell, np.asarray(true_counts, float))
        for m in self.modes:
            c = np.asarray(decoded_counts[m], float)
            if c.ndim == 2:  # one row per UAV: the largest count any flying UAV plans with
                rows = c[~np.isnan(c).all(axis=1)] if len(c) else c
                self.decoded_max[m].append(float(np.max(rows)) if rows.size else 0.0)
            else:
                self.decoded_max[m].append(float(np.max(c)) if c.size else 0.0)
            self._cell_max(self.decoded_max_per_cell[m], c)
            e = np.asarray(picture_errors_m[m], float)
            self.picture_error_m[m].append(float(np.median(e)) if e.size else float("nan"))
            self.picture_error_p95_m[m].append(float(np.percentile(e, 95)) if e.size
                                               else float("nan"))
            self.picture_error_pool[m].add(e)
        flying = ~np.isnan(true_pos_m).any(axis=1)
        self.airborne.append(int(np.count_nonzero(flying)))
        for i in np.flatnonzero(flying):
            p = true_pos_m[i]
            self.uavs[i].flown_t_s.append(t_s)
            self.uavs[i].flown_m.append((float(p[0]), float(p[1]), float(p[2])))
        self._separation(t_s, true_pos_m, flying)
        closest = self._closest_since_tick_m
        self.separation_t_m.append(closest if np.isfinite(closest) else float("nan"))
        self._closest_since_tick_m = float("inf")

    def check_separation(self, t_s: float, true_pos_m: np.ndarray) -> None:
        """Separation only, between samples (the runner checks it more often than it ticks,
        so a close pass between two samples is not missed). NaN rows: not flying."""
        pos = np.asarray(true_pos_m, float)
        self._separation(t_s, pos, ~np.isnan(pos).any(axis=1))

    def tally(self, t_s: float, mode: str, *, heard: int, decoded: int) -> None:
        """Optional, once a tick: `mode`'s squitter tally so far (cumulative), for the decoded
        share over time. It also sets `squitters[mode]`, so a runner that calls it need not."""
        if mode not in self.squitters:
            raise ValueError(f"mode: {mode!r} is not one of this record's {self.modes}")
        if heard < 0 or decoded < 0:
            raise ValueError(f"heard, decoded: a tally cannot be negative, got {heard}, {decoded}")
        self.squitter_t[mode].append((float(t_s), int(heard), int(decoded)))
        self.squitters[mode] = Squitters(int(heard), int(decoded))

    def memory(self, t_s: float, rss_mib: float) -> None:
        """Optional: the process's resident memory at t_s (for the report's flat-memory check)."""
        self.rss_t.append((float(t_s), float(rss_mib)))

    @staticmethod
    def _cell_max(into: np.ndarray, counts: np.ndarray) -> None:
        """Fold one tick's counts per cell ((n_cells,), or one row per UAV) into `into`."""
        rows = counts.reshape(-1, counts.shape[-1]) if counts.size else counts
        rows = rows[~np.isnan(rows).all(axis=1)] if rows.size else rows
        if rows.size and rows.shape[-1] == len(into):
            np.fmax(into, np.nanmax(rows, axis=0), out=into)

    def _separation(self, t_s: float, pos_m: np.ndarray, flying: np.ndarray) -> None:
        idx = np.flatnonzero(flying)
        if len(idx) < 2:
            return
        p = pos_m[idx]
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        iu = np.triu_indices(len(idx), 1)
        du = d[iu]
        k = int(np.argmin(du))
        dmin = float(du[k])
        if dmin < self.min_separation_m:
            self.min_separation_m = dmin
            self.min_separation_at = (t_s, int(idx[iu[0][k]]), int(idx[iu[1][k]]))
        # Only the pairs under the margin are visited (the runner checks many times a second).
        for j in np.flatnonzero(du < self.margin_m):
            a, b = iu[0][j], iu[1][j]
            mid = (p[a] + p[b]) / 2.0
            self.conflicts.append(Conflict(t_s, int(idx[a]), int(idx[b]), float(du[j]),
                                           (float(mid[0]), float(mid[1]), float(mid[2]))))
        self._closest_since_tick_m = min(self._closest_since_tick_m, dmin)
