"""The fleet's set-up: the paper's Figs. 12-13 scenario (planner.sim) placed on the map.

Table 3 airspace (1000x1000x250 m, 5x5x5 cells, 75 buildings), 5 start/goal sets at least 5
cells apart, take-offs spread over 200 s, 5 m/s; UAV i flies set i mod 5. Each UAV gets its
own ICAO address and its transmitter's own carrier offset. The ground station's antenna
stands outside the airspace (GROUND_M): under the fleet, passing UAVs would overload it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavlink_bridge.geo import Origin
from planner.airspace import Airspace, table3_airspace
from planner.sim import Pair, SimConfig, random_pairs, takeoff_times

ORIGIN = Origin(52.3560, 4.9520, 0.0)
# A rooftop antenna 200 m outside the airspace's south edge: every UAV 200-1400 m away, so
# none overloads it (a receiver under the fleet would be blinded by the UAVs passing over it).
GROUND_M = (500.0, -200.0, 10.0)
FIRST_ICAO = 0xA10000
# The UAVs of one start/goal set each have their own pad and their own goal point, this far
# apart around the set's point (in its cell, clear of buildings): ten vehicles on one spot
# would collide on it as they take off or land, whatever the planner does.
PAD_SPACING_M = 10.0
CARRIER_SPREAD_HZ = 100e3  # each transmitter's carrier within +-100 kHz of 1090 MHz
# The UAVs of one set share every face their route crosses; the attraction mechanism alone
# sends each through the same point (the allowed region's centre), so a follower flies into
# a UAV holding there (a 50-UAV run measured 0.02 m). Member j of a set flies lane j of a
# 3 x 3 lattice instead (PlannerParams.lane_right_m/lane_up_m): right of its travel by 5, 15
# or 25 m, and 8 m below, level with or above the centre (6 m apart, two members of a set
# passed within 3.0 m); members nine apart (launched about 180 s apart at the paper's scale)
# share a lane.
LANE_RIGHT_M = (5.0, 15.0, 25.0)
LANE_UP_M = (-8.0, 0.0, 8.0)


def lane_of(member: int) -> tuple[float, float]:
    """(right_m, up_m) of the lane of member `member` (0 first) of a start/goal set.

    The lattice is walked on diagonals, so members launched one after the other differ in
    both coordinates: where a wall next to the face leaves no room to the right, their
    heights still differ."""
    n = len(LANE_RIGHT_M)
    j = member % (n * len(LANE_UP_M))
    col, row = j % n, (j % n + j // n) % len(LANE_UP_M)
    return LANE_RIGHT_M[col], LANE_UP_M[row]


@dataclass(frozen=True)
class FleetScenario:
    """Who flies from where to where, when, with which address and carrier."""

    airspace: Airspace
    pairs: list[Pair]
    starts_m: np.ndarray  # (N, 3)
    goals_m: np.ndarray  # (N, 3)
    takeoffs_s: np.ndarray  # (N,) sorted
    icaos: list[int]
    offsets_hz: np.ndarray  # (N,)
    lanes_m: list[tuple[float, float]]  # per UAV: (right_m, up_m) of its lane, lane_of()

    @property
    def n_uavs(self) -> int:
        return len(self.icaos)


def build_scenario(n_uavs: int, seed: int, *, launch_window_s: float | None = None,
                   config: SimConfig | None = None) -> FleetScenario:
    """The paper's scenario for n_uavs (planner.sim's SimConfig; its launch window unless
    launch_window_s is given), drawn from seed."""
    cfg = config or SimConfig(n_uavs=n_uavs)
    if launch_window_s is not None:
        cfg = SimConfig(n_uavs=n_uavs, launch_window_s=launch_window_s,
                        n_pairs=cfg.n_pairs, min_cells_apart=cfg.min_cells_apart)
    elif cfg.n_uavs != n_uavs:
        cfg = SimConfig(n_uavs=n_uavs, launch_window_s=cfg.launch_window_s)
    rng = np.random.default_rng([seed, 14])
    air = table3_airspace(rng)
    pairs = random_pairs(air, cfg.n_pairs, cfg.min_cells_apart, rng)
    times = takeoff_times(cfg, rng)
    starts = np.empty((n_uavs, 3))
    goals = np.empty((n_uavs, 3))
    for j, pair in enumerate(pairs):
        members = list(range(j, n_uavs, len(pairs)))
        if not members:
            continue
        starts[members] = pads(air, pair.start_m, len(members))
        goals[members] = pads(air, pair.goal_m, len(members))
    icaos = [FIRST_ICAO + 7 * i for i in range(n_uavs)]
    offsets = rng.uniform(-CARRIER_SPREAD_HZ, CARRIER_SPREAD_HZ, n_uavs)
    lanes = [lane_of(k // len(pairs)) for k in range(n_uavs)]
    return FleetScenario(air, pairs, starts, goals, times, icaos, offsets, lanes)


def pads(airspace: Airspace, centre_m: np.ndarray, n: int,
         spacing_m: float = PAD_SPACING_M, margin_m: float = 2.0) -> np.ndarray:
    """n points on a square grid around centre_m (nearest first) in its cell, each clear of
    the buildings by margin_m."""
    cell = airspace.cell_of(centre_m)
    box = airspace.cell_box(cell)
    lo, hi = np.asarray(box.min_m), np.asarray(box.max_m)
    out: list[np.ndarray] = []
    r = 0
    while len(out) < n:
        ring = [(i, j) for i in range(-r, r + 1) for j in range(-r, r + 1)
                if max(abs(i), abs(j)) == r]
        if r > 0 and all(not (lo[0] <= centre_m[0] + i * spacing_m <= hi[0])
                         and not (lo[1] <= centre_m[1] + j * spacing_m <= hi[1])
                         for i, j in ring):
            raise ValueError(f"no room for {n} pads of {spacing_m:g} m in cell {cell}")
        for i, j in sorted(ring, key=lambda ij: (ij[0] ** 2 + ij[1] ** 2, ij)):
            p = np.array([centre_m[0] + i * spacing_m, centre_m[1] + j * spacing_m,
                          centre_m[2]])
            if (np.all(p >= lo) and np.all(p <= hi) and airspace.free_point(p, margin_m)
                    and len(out) < n):
                out.append(p)
        r += 1
    return np.array(out)
