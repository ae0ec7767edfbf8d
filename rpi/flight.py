"""The route the service flies: planned by planner.route, kept per cell, re-planned around
sudden obstacles with planner.replan, and turned into missions by mavlink_bridge.mission.

Pure functions of their inputs and a seeded Generator; the MAVLink side is in rpi/service.py.
Waypoint index k is an index into the joined route (start = 0, goal = last); the mission flies
waypoints 1..last after a NAV_TAKEOFF over the start, as a multirotor takes off vertically.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from mavlink_bridge.geo import Origin
from mavlink_bridge.mission import MissionItem, mission_from_route
from mavlink_bridge.mission_client import compare_missions
from planner.airspace import Airspace, boxes_near
from planner.attraction import horizontal_turns_deg
from planner.cell import CellProblem
from planner.collision import conflicts, path_is_clear
from planner.geometry import Box
from planner.params import PlannerParams
from planner.pso_rrt import plan_cell
from planner.replan import replan_around
from planner.route import RouteResult, RouteScenario, plan_route
from planner.ssp import SspWeights, cell_costs
from planner.window import slide


class PlanError(RuntimeError):
    """No route could be planned, or a re-plan could not clear an obstacle."""


@dataclass
class Leg:
    """The part of the route inside one cell: entry point first, exit point last."""

    cell: int
    waypoints: np.ndarray


@dataclass
class Route:
    """A planned route as legs, one per SSP cell; legs share their junction points."""

    legs: list[Leg]
    ssp_cost: float
    plan_cost: float  # sum of the cells' eq. 4 costs when planned
    history: list[dict] = field(default_factory=list)  # re-plans applied to this route

    @classmethod
    def from_result(cls, res: RouteResult) -> Route:
        """The legs of a feasible planner.route result."""
        legs = [Leg(int(n), np.asarray(r.waypoints, float))
                for n, r in zip(res.cells, res.cell_results, strict=True)]
        return cls(legs, float(res.cost), float(sum(r.cost for r in res.cell_results)))

    @property
    def cells(self) -> list[int]:
        """The SSP cells in order."""
        return [leg.cell for leg in self.legs]

    def offsets(self) -> list[int]:
        """Index in the joined route of each leg's first waypoint."""
        out, k = [], 0
        for leg in self.legs:
            out.append(k)
            k += len(leg.waypoints) - 1
        return out

    def waypoints(self) -> np.ndarray:
        """The joined route, junction points once."""
        parts = [leg.waypoints if i == 0 else leg.waypoints[1:] for i, leg in enumerate(self.legs)]
        return np.vstack(parts)

    def cell_at(self, k: int) -> int:
        """The cell of the leg that joined waypoint k ends (the leg flown to reach it)."""
        offs = self.offsets()
        for leg, o in zip(self.legs, offs, strict=True):
            if k <= o + len(leg.waypoints) - 1:
                return leg.cell
        return self.legs[-1].cell

    def length_m(self) -> float:
        """Length of the joined route."""
        w = self.waypoints()
        return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


@dataclass(frozen=True)
class ReplanInfo:
    """What one re-plan did, for the log, the status line and the report."""

    obstacle_id: str
    cells: list[int]  # cells whose legs changed
    changed_waypoints: list[int]  # joined indices in the new route
    resume_index: int  # joined index of the waypoint to fly to next
    time_s: float
    note: str


def weights_of(params: PlannerParams) -> SspWeights:
    """SSP weights from the planner parameters."""
    return SspWeights(k1=params.k1, k2=params.k2)


def plan_initial(airspace: Airspace, uav_counts: np.ndarray, start: np.ndarray,
                 goal: np.ndarray, params: PlannerParams, rng: np.random.Generator,
                 sudden: Mapping[str, Box] | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 ) -> tuple[Route, list[ReplanInfo]]:
    """SSP + PSO-RRT from start to goal with the sudden obstacles in each cell's cost; then a
    Bi-RRT detour around any that the route still runs into (one that holds a cell's entry
    or exit point, which planner.route leaves out of that cell).

    A UAV with a lane (PlannerParams.lane_right_m/lane_up_m) whose lane admits no route
    (an exit moved off the centre can leave a cell no path within the turn limit) plans once
    more in the centre lane: better the shared points than no flight."""
    boxes = list((sudden or {}).values())
    scenario = RouteScenario(airspace, np.asarray(uav_counts), np.asarray(start, float),
                             np.asarray(goal, float), params)
    res = plan_route(scenario, rng, progress=progress, sudden=boxes)
    if not res.feasible and (params.lane_right_m != 0.0 or params.lane_up_m != 0.0):
        params = replace(params, lane_right_m=0.0, lane_up_m=0.0)
        scenario = replace(scenario, params=params)
        res = plan_route(scenario, rng, progress=progress, sudden=boxes)
    if not res.feasible:
        ends = [np.round(np.asarray(p, float), 1).tolist() for p in (start, goal)]
        raise PlanError(f"no route from {ends[0]} to {ends[1]}: {res.note}")
    route = Route.from_result(res)
    infos = []
    for oid, box in (sudden or {}).items():
        others = [b for k, b in (sudden or {}).items() if k != oid]
        route, info = avoid(route, airspace, 0, None, oid, box, others, params, rng)
        if info is not None:
            infos.append(info)
    return route, infos


def _usable_sudden(others: list[Box], cell: Box, p0: np.ndarray, p1: np.ndarray,
                   margin_m: float) -> list[Box]:
    """Sudden obstacles within the margin of the cell (`boxes_near`: one just outside a face
    still constrains paths inside) that hold neither end point (those cannot be fled)."""
    return [b for b in boxes_near(others, cell, margin_m)
            if not (b.contains(p0, margin_m) or b.contains(p1, margin_m))]


def _turn_deg(d0: np.ndarray, d1: np.ndarray) -> float:
    """Change of horizontal heading from direction d0 to d1 (0 when either is vertical)."""
    return float(horizontal_turns_deg(np.array([-d0, [0.0, 0.0, 0.0], d1]))[0])


def avoid(route: Route, airspace: Airspace, next_index: int, vehicle_m: np.ndarray | None,
          obstacle_id: str, obstacle: Box, others: list[Box], params: PlannerParams,
          rng: np.random.Generator) -> tuple[Route, ReplanInfo | None]:
    """Re-plan the not-yet-flown legs that conflict with `obstacle` (Bi-RRT, planner.replan).

    next_index is the joined waypoint the vehicle flies to; vehicle_m its position (None
    before take-off). The vehicle's own segment is re-planned from its position only when the
    obstacle sits on it; otherwise the detours start at waypoints, so the result does not
    depend on where exactly between two waypoints the vehicle was.
    """
    import time

    t0 = time.perf_counter()
    m = params.margin_m
    wps = route.waypoints()
    if vehicle_m is not None:
        current = np.vstack([vehicle_m, wps[next_index]])
        from_vehicle = bool(conflicts(current, [obstacle], m))
    else:
        from_vehicle = False
    remaining = wps[next_index:]
    if not from_vehicle and not conflicts(remaining, [obstacle], m):
        return route, None
    new_legs: list[Leg] = []
    changed_cells: list[int] = []
    notes: list[str] = []
    pending_exit: list[Box] | None = None  # set after a detour: check the turn out of it
    offs = route.offsets()
    for leg, o in zip(route.legs, offs, strict=True):
        last = o + len(leg.waypoints) - 1
        if last <= next_index and not (from_vehicle and last == next_index and o < next_index):
            new_legs.append(leg)  # already flown
            continue
        j = max(0, next_index - o)  # first waypoint of this leg still ahead
        kept = leg.waypoints[:j]
        local = leg.waypoints[j:]
        use_vehicle = from_vehicle and o < next_index <= last
        if use_vehicle and vehicle_m is not None:
            local = np.vstack([vehicle_m, local])
        if len(local) < 2 or not conflicts(local, [obstacle], m):
            if pending_exit is not None and j == 0:
                rejoined = _rejoin(leg, new_legs[-1], airspace, pending_exit, params, rng,
                                   notes)
                if rejoined is not leg:
                    changed_cells.append(leg.cell)
                leg = rejoined
            pending_exit = None
            new_legs.append(leg)
            continue
        pending_exit = None
        cell = airspace.cell_box(leg.cell)
        p0, p1 = local[0], local[-1]
        if obstacle.contains(p0, m) or obstacle.contains(p1, m):
            what = "vehicle" if use_vehicle else "entry"
            raise PlanError(f"obstacle {obstacle_id} covers the {what} or exit point of cell "
                            f"{leg.cell}; it cannot be avoided in that cell")
        if use_vehicle and not cell.contains(p0):
            p0 = np.clip(p0, cell.min_m, cell.max_m)
            local[0] = p0
        # The heading the vehicle arrives at p0 with: the segment it flies (from the vehicle),
        # the leg's previous segment, or the previous leg's last one; the detour keeps C3 there.
        if use_vehicle:
            arrival = wps[next_index] - wps[next_index - 1] if next_index > 0 else None
        elif j > 0:
            arrival = leg.waypoints[j] - leg.waypoints[j - 1]
        elif new_legs:
            arrival = new_legs[-1].waypoints[-1] - new_legs[-1].waypoints[-2]
        else:
            arrival = None
        sudden = _usable_sudden(others, cell, p0, p1, m)
        problem = CellProblem(cell, airspace.static_in_cell(leg.cell, margin_m=m), sudden,
                              tuple(p0), tuple(p1), margin_m=m,
                              arrival_dir=None if arrival is None else tuple(arrival))
        res = replan_around(local, problem, obstacle, params, rng)
        if not res.clear:
            raise PlanError(f"re-plan around {obstacle_id} in cell {leg.cell} failed: {res.note}")
        notes.append(f"cell {leg.cell}: {res.note}")
        path = res.path[1:] if use_vehicle else res.path
        new_legs.append(Leg(leg.cell, np.vstack([kept, path]) if len(kept) else path))
        changed_cells.append(leg.cell)
        pending_exit = [*others, obstacle]
    new = Route(new_legs, route.ssp_cost, route.plan_cost, list(route.history))
    new_wps = new.waypoints()
    # A waypoint is new when no waypoint of the old route sits where it does.
    d = np.linalg.norm(new_wps[:, None, :] - wps[None, :, :], axis=2).min(axis=1)
    changed = [int(k) for k in np.nonzero(d > 1e-6)[0]]
    info = ReplanInfo(obstacle_id, changed_cells, changed, next_index,
                      time.perf_counter() - t0, "; ".join(notes))
    new.history.append({"obstacle": obstacle_id, "cells": changed_cells,
                        "changed_waypoints": [changed[0], changed[-1]] if changed else [],
                        "resume_index": next_index})
    return new, info


def _rejoin(leg: Leg, before: Leg, airspace: Airspace, sudden: list[Box],
            params: PlannerParams, rng: np.random.Generator, notes: list[str]) -> Leg:
    """`leg` as it is when the detoured leg before it still meets it within the turn limit;
    else `leg` re-planned through its cell arriving with the detour's last heading."""
    arrival = before.waypoints[-1] - before.waypoints[-2]
    w = leg.waypoints
    if _turn_deg(arrival, w[1] - w[0]) <= params.max_turn_deg + 1e-6:
        return leg
    m = params.margin_m
    cell = airspace.cell_box(leg.cell)
    problem = CellProblem(cell, airspace.static_in_cell(leg.cell, margin_m=m),
                          _usable_sudden(sudden, cell, w[0], w[-1], m), tuple(w[0]),
                          tuple(w[-1]), margin_m=m, arrival_dir=tuple(arrival))
    res = plan_cell(problem, params, rng)
    if not res.feasible:
        notes.append(f"cell {leg.cell}: kept; no path keeps the turn from the detour "
                     f"({res.note})")
        return leg
    notes.append(f"cell {leg.cell}: re-planned to keep the turn from the detour")
    return Leg(leg.cell, np.asarray(res.waypoints, float))


def route_conflicts(route: Route, next_index: int, vehicle_m: np.ndarray | None,
                    obstacles: Mapping[str, Box], margin_m: float) -> list[str]:
    """Ids of the obstacles that the rest of the route (from the vehicle on) runs into."""
    wps = route.waypoints()[next_index:]
    if vehicle_m is not None:
        wps = np.vstack([vehicle_m, wps])
    return [oid for oid, b in obstacles.items() if not path_is_clear(wps, [b], margin_m)]


def window_reroute(route: Route, airspace: Airspace, next_index: int,
                   uav_counts: np.ndarray, goal: np.ndarray, params: PlannerParams,
                   rng: np.random.Generator,
                   sudden: Mapping[str, Box] | None = None) -> Route | None:
    """The SSP sliding window on entering a cell: a new tail route when the DP now prefers one.

    The DP re-runs from the cell of the next waypoint with the current counts; when its route
    differs from the cells still ahead, the tail is re-planned from that waypoint by
    planner.route (with the sudden obstacles known now, arriving with the heading of the
    segment being flown, so the turn where it joins stays within C3) and joined to what was
    flown. None when the route stands.
    """
    wps = route.waypoints()
    if next_index >= len(wps) - 1:
        return None
    here = route.cell_at(next_index + 1)
    ahead = route.cells[route.cells.index(here):]
    costs = cell_costs(airspace.static_counts(), uav_counts, weights_of(params))
    goal_cell = airspace.cell_of(goal)
    step = slide(airspace.cells, costs, here, goal_cell, previous_route=ahead,
                 length=params.window_cells)
    if not step.replanned or step.route == ahead:
        return None
    start = wps[next_index]
    scenario = RouteScenario(airspace, np.asarray(uav_counts), start, np.asarray(goal, float),
                             params)
    arrival = wps[next_index] - wps[next_index - 1] if next_index > 0 else None
    res = plan_route(scenario, rng, arrival_dir=arrival,
                     sudden=list((sudden or {}).values()))
    if not res.feasible:
        return None
    tail = Route.from_result(res)
    flown = _legs_up_to(route, next_index)
    return Route(flown + tail.legs, route.ssp_cost, route.plan_cost, list(route.history))


def _legs_up_to(route: Route, k: int) -> list[Leg]:
    """The legs that end at or before joined waypoint k, the one holding k cut there."""
    out = []
    for leg, o in zip(route.legs, route.offsets(), strict=True):
        last = o + len(leg.waypoints) - 1
        if last <= k:
            out.append(leg)
        elif o < k:
            out.append(Leg(leg.cell, leg.waypoints[: k - o + 1]))
            break
        else:
            break
    return out


@dataclass(frozen=True)
class MissionLayout:
    """Where the route's waypoints sit in the mission: seq = k - 1 + first_seq."""

    first_seq: int  # seq of joined waypoint 1 (after [home] and NAV_TAKEOFF)
    count: int  # items in the mission

    def seq_of(self, k: int) -> int:
        """Mission seq of joined waypoint k (k >= 1)."""
        return k - 1 + self.first_seq

    def index_of(self, seq: int) -> int:
        """Joined waypoint index the vehicle flies to while seq is current (0: taking off)."""
        return max(0, seq - self.first_seq + 1)


def route_mission(route: Route, origin: Origin, *, frame: str, end: str,
                  home_item: bool) -> tuple[list[MissionItem], MissionLayout]:
    """The mission of a route: [home], NAV_TAKEOFF over the start, waypoints 1..n, LAND/RTL."""
    items = mission_from_route(route.waypoints().tolist(), origin, frame=frame, end=end,
                               home_item=home_item)
    first = 2 if home_item else 1
    return items, MissionLayout(first, len(items))


def mission_differences(sent: list[MissionItem], got: list[MissionItem], *, is_px4: bool,
                        is_ardupilot: bool) -> list[str]:
    """How the mission read back differs from ours, judged as MissionClient.upload(verify=True)
    judges it: ArduPilot keeps only some waypoint params (AP_Mission packs them per vehicle),
    so params are not compared there; seq 0 is the vehicle's home wherever we sent one."""
    return compare_missions(sent, got, skip_home=not is_px4, check_params=not is_ardupilot)
