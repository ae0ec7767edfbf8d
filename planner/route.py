"""A full route: SSP across cells, an attraction exit point per cell, the cell planner inside each.

Route scenario JSON (`adsb-bridge plan route`):

{"airspace": {"size_m": [1000, 1000, 250], "cells": [5, 5, 5], "origin_m": [0, 0, 0]},
 "static_obstacles": [{"min": [x, y, 0], "size": [dx, dy, dz]}, ...],
 "uav_counts": {"27": 3}, "start": [x, y, z], "goal": [x, y, z],
 "attraction": true, "params": {...PlannerParams overrides...}}

origin_m, uav_counts, attraction and params are optional.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner.airspace import Airspace, boxes_near, clearance_m, counts_from_mapping
from planner.attraction import NoExitError, exit_point, horizontal_turns_deg
from planner.cell import CellProblem
from planner.geometry import Box, vec3
from planner.limits import MAX_CELLS
from planner.params import PlannerParams
from planner.pso_rrt import CellResult, plan_cell
from planner.scenario import (
    ScenarioError,
    check_keys,
    check_obstacle_load,
    parse_boxes,
    parse_point,
    read_json,
)
from planner.ssp import SspRoute, SspWeights, cell_costs, plan_ssp
from planner.window import windows_along


@dataclass(frozen=True)
class RouteScenario:
    """A validated route problem."""

    airspace: Airspace
    uav_counts: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    params: PlannerParams = field(default_factory=PlannerParams)
    attraction: bool = True


@dataclass
class RouteResult:
    """The SSP route, its cost, the joined waypoints and what each cell planner returned."""

    cells: list[int]
    cost: float
    waypoints: np.ndarray
    length_m: float
    feasible: bool
    exits: list[np.ndarray]
    cell_results: list[CellResult]
    time_s: float
    note: str
    # Largest change of horizontal heading where two cells' paths meet. Each cell planner
    # holds it to C3 through CellProblem.arrival_dir, so it is within the limit when feasible.
    max_junction_turn_deg: float = 0.0

    def to_json(self) -> dict:
        """The JSON object of `adsb-bridge plan route`."""
        return {
            "cells": [int(n) for n in self.cells],
            "cost": float(self.cost),
            "waypoints": [[round(float(c), 4) for c in p] for p in self.waypoints],
            "length_m": float(self.length_m) if math.isfinite(self.length_m) else None,
            "feasible": bool(self.feasible),
            "exits": [[round(float(c), 4) for c in p] for p in self.exits],
            "cell_costs": [
                float(r.cost) if math.isfinite(r.cost) else None for r in self.cell_results
            ],
            "max_junction_turn_deg": round(float(self.max_junction_turn_deg), 3),
            "time_s": round(self.time_s, 6),
            "note": self.note,
        }


def _point(value: Any, name: str) -> np.ndarray:
    return np.asarray(parse_point(value, name), dtype=float)


def _airspace_fields(d: Any) -> tuple[Box, tuple[int, int, int]]:
    if not isinstance(d, dict):
        raise ScenarioError("airspace: must be an object with size_m and cells")
    check_keys(d, {"size_m", "cells", "origin_m"}, ("size_m", "cells"), "airspace.")
    size = _point(d["size_m"], "airspace.size_m")
    for i, s in enumerate(size):
        if s <= 0:
            raise ScenarioError(f"airspace.size_m[{i}]: must be positive, got {s:g}")
    origin = _point(d.get("origin_m", [0, 0, 0]), "airspace.origin_m")
    cells = d["cells"]
    if not isinstance(cells, list) or len(cells) != 3:
        raise ScenarioError(f"airspace.cells: must be three positive integers, got {cells!r}")
    for i, c in enumerate(cells):
        if isinstance(c, bool) or not isinstance(c, int) or c < 1:
            raise ScenarioError(f"airspace.cells[{i}]: must be a positive integer, got {c!r:.40}")
        if c > MAX_CELLS:
            raise ScenarioError(f"airspace.cells[{i}]: must be <= {MAX_CELLS} (the limit), "
                                f"got {c!r:.40}")
    if cells[0] * cells[1] * cells[2] > MAX_CELLS:
        raise ScenarioError(f"airspace.cells: {cells[0]} x {cells[1]} x {cells[2]} = "
                            f"{cells[0] * cells[1] * cells[2]} cells, more than the limit of "
                            f"{MAX_CELLS}")
    box = Box(vec3(origin), vec3(size))
    return box, (cells[0], cells[1], cells[2])


def route_from_dict(d: Any) -> RouteScenario:
    """Validate a route scenario object; every error names the field."""
    if not isinstance(d, dict):
        raise ScenarioError("scenario: must be a JSON object")
    check_keys(d, {"airspace", "static_obstacles", "uav_counts", "start", "goal", "params",
                   "attraction"}, ("airspace", "start", "goal"))
    bounds, cells = _airspace_fields(d["airspace"])
    static = parse_boxes(d, "static_obstacles")
    for i, b in enumerate(static):
        if b.min_m[2] != bounds.min_m[2]:
            raise ScenarioError(
                f"static_obstacles[{i}].min[2]: a building stands on the ground "
                f"(z = {bounds.min_m[2]:g}), got {b.min_m[2]:g}"
            )
        if not b.intersects(bounds):
            raise ScenarioError(f"static_obstacles[{i}]: lies outside the airspace")
    airspace = Airspace(bounds, cells, tuple(static))
    counts = d.get("uav_counts", {})
    if not isinstance(counts, dict):
        raise ScenarioError("uav_counts: must be an object {\"cell number\": count}")
    try:
        aec = counts_from_mapping(airspace, counts)
        params = PlannerParams.from_dict(d.get("params"))
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    check_obstacle_load(len(static), params)
    attraction = d.get("attraction", True)
    if not isinstance(attraction, bool):
        raise ScenarioError(f"attraction: must be true or false, got {attraction!r}")
    ends = {}
    for name in ("start", "goal"):
        p = _point(d[name], name)
        if not airspace.contains(p):
            raise ScenarioError(
                f"{name}: {p.tolist()} is outside the airspace "
                f"{list(bounds.min_m)}..{list(bounds.max_m)}"
            )
        for i, b in enumerate(static):
            if clearance_m(p[None], [b])[0] <= params.margin_m:
                where = "inside" if b.contains(p) else f"within {params.margin_m:g} m of"
                raise ScenarioError(f"{name}: {p.tolist()} is {where} static_obstacles[{i}]")
        ends[name] = p
    if np.array_equal(ends["start"], ends["goal"]):
        raise ScenarioError(f"goal: equals start {ends['start'].tolist()}; there is nothing to "
                            "plan")
    return RouteScenario(airspace, aec, ends["start"], ends["goal"], params, attraction)


def load_route(path: str | Path) -> RouteScenario:
    """Read and validate a route scenario file."""
    return route_from_dict(read_json(path))


def cell_exit(
    airspace: Airspace,
    window: list[int],
    entry: np.ndarray,
    *,
    params: PlannerParams,
    attraction: bool,
    arrival_dir: np.ndarray | None = None,
    after: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The exit point of the window's first cell, entered at `entry` flying `arrival_dir`.

    Exits that keep the heading change at the entry within the turn limit are preferred, so
    the cell planner, which must keep that turn (CellProblem.arrival_dir), has room to.
    `after` is the point the next cell must reach, given for the last exit (pitch rule).
    """
    e = np.asarray(entry, dtype=float)
    before = None if arrival_dir is None else e - np.asarray(arrival_dir, dtype=float)
    return exit_point(
        airspace, window, attraction=attraction, margin_m=params.margin_m, entry=e,
        after=after, max_pitch_deg=params.max_pitch_deg, heading_from=before,
        max_turn_deg=params.max_turn_deg, rng=rng, lane_right_m=params.lane_right_m,
        lane_up_m=params.lane_up_m,
    )


def plan_route(
    scenario: RouteScenario,
    rng: np.random.Generator,
    *,
    planner: str = "pso-rrt",
    deadline_s_per_cell: float | None = None,
    attraction: bool | None = None,
    progress: Callable[[int, int], None] | None = None,
    arrival_dir: np.ndarray | None = None,
    hold_junction_turns: bool = True,
    sudden: Sequence[Box] | None = None,
    exit_rng: np.random.Generator | None = None,
) -> RouteResult:
    """SSP route from start to goal, then the cell planner through every cell in turn.

    Cells are planned in flight order. Each cell's exit point is chosen, and its path
    planned, knowing the heading the previous cell's path arrives with, so the turn at every
    junction is held to C3 like any turn inside a cell. `arrival_dir` is the heading at the
    start (None: from hover). `hold_junction_turns=False` plans each cell on its own, as the
    paper does; exits then prefer small turns along the chain of exit points only.

    The UAV counts are those of the scenario, so re-running the DP on every cell entry (the
    sliding window) gives back the same route; the window still sets each exit point.
    `progress(done, total)` is called with 0 before the first cell and after each cell.

    `sudden` obstacles (traffic safety boxes, broadcasts) are known at planning time: each
    cell's planner gets those within the margin of the cell (`boxes_near`), so they count in
    its cost and its collision check, and exit points keep clear of them where the face
    allows. One that holds a cell's entry or exit point cannot be flown around inside that
    cell; it is left out there and named in the note.

    `exit_rng` draws each exit point at random from the allowed part of the face instead of
    nearest its centre; with attraction off this is the paper's baseline (a random exit).
    """
    t0 = time.perf_counter()
    a, params = scenario.airspace, scenario.params
    pull = scenario.attraction if attraction is None else attraction
    weights = SspWeights(k1=params.k1, k2=params.k2)
    costs = cell_costs(a.static_counts(), scenario.uav_counts, weights)
    start_cell, goal_cell = a.cell_of(scenario.start), a.cell_of(scenario.goal)
    ssp = plan_ssp(a.cells, costs, start_cell, goal_cell)
    windows = windows_along(ssp.cells, params.window_cells)
    goal = np.asarray(scenario.goal, dtype=float)
    entry = np.asarray(scenario.start, dtype=float)
    arrival = None if arrival_dir is None else np.asarray(arrival_dir, dtype=float)
    exits: list[np.ndarray] = []
    results: list[CellResult] = []
    pieces: list[np.ndarray] = []
    notes: list[str] = []
    left_out: list[str] = []
    sud = list(sudden or [])
    # Exit points keep clear of sudden obstacles as of buildings; if no point of a face is
    # clear of both, fall back to buildings only (the cell planner then says what it can).
    exit_air = replace(a, static=a.static + tuple(sud)) if sud else a
    if progress is not None:
        progress(0, len(ssp.cells))
    last = len(ssp.cells) - 1
    for i, n in enumerate(ssp.cells):
        if i < last:
            after = goal if i == last - 1 else None
            try:
                try:
                    target = cell_exit(exit_air, windows[i], entry, params=params,
                                       attraction=pull, arrival_dir=arrival, after=after,
                                       rng=exit_rng)
                except NoExitError:
                    if exit_air is a:
                        raise
                    target = cell_exit(a, windows[i], entry, params=params, attraction=pull,
                                       arrival_dir=arrival, after=after, rng=exit_rng)
            except NoExitError as exc:
                return _no_route(ssp, exits, results, t0, f"no path: {exc}")
            exits.append(target)
        else:
            target = goal
        held = arrival if hold_junction_turns else None
        cell_sudden = boxes_near(sud, a.cell_box(n), params.margin_m) if sud else []
        blocking = [b for b in cell_sudden
                    if min(b.distance_m(entry), b.distance_m(target)) <= params.margin_m]
        if blocking:
            left_out.append(f"cell {n}: {len(blocking)} sudden obstacle(s) hold its entry or "
                            "exit point, left out there")
            cell_sudden = [b for b in cell_sudden if b not in blocking]
        problem = CellProblem(
            a.cell_box(n), a.static_in_cell(n, params.margin_m), cell_sudden, tuple(entry),
            tuple(target),
            margin_m=params.margin_m,
            arrival_dir=None if held is None else vec3(held),
        )
        res = plan_cell(problem, params, rng, planner=planner, deadline_s=deadline_s_per_cell)
        if len(res.waypoints) == 0 and arrival is not None:
            # No path keeps the junction turn: fly one that does not, and say so.
            free = problem.with_endpoints(problem.start, problem.goal)
            res = plan_cell(free, params, rng, planner=planner, deadline_s=deadline_s_per_cell)
            if len(res.waypoints):
                res.feasible = False
                res.note = f"junction turn beyond the limit: {res.note}"
        results.append(res)
        if progress is not None:
            progress(i + 1, len(ssp.cells))
        if not res.feasible:
            notes.append(f"cell {n}: {res.note}")
        if len(res.waypoints) == 0:
            break
        # The first waypoint of a cell repeats the last of the previous one.
        pieces.append(res.waypoints if not pieces else res.waypoints[1:])
        arrival = res.waypoints[-1] - res.waypoints[-2] if hold_junction_turns else target - entry
        entry = target
    if len(pieces) < len(ssp.cells):
        return _no_route(ssp, exits, results, t0, "no path: " + "; ".join(notes))
    waypoints = np.vstack(pieces)
    length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    turns = horizontal_turns_deg(waypoints)
    junctions = np.cumsum([len(r.waypoints) - 1 for r in results])[:-1]
    junction_turn = float(turns[junctions - 1].max()) if len(junctions) else 0.0
    # A baseline planner may return a collision-free path that breaks C1-C7 in some cell: the
    # route is kept (so it can be drawn and measured) but is not feasible.
    feasible = all(r.feasible for r in results)
    note = planner if feasible else "infeasible: " + "; ".join(notes)
    if left_out:
        note += "; " + "; ".join(left_out)
    return RouteResult(cells=ssp.cells, cost=ssp.cost, waypoints=waypoints, length_m=length,
                       feasible=feasible, exits=exits, cell_results=results,
                       time_s=time.perf_counter() - t0, note=note,
                       max_junction_turn_deg=junction_turn)


def _no_route(ssp: SspRoute, exits: list[np.ndarray], results: list[CellResult], t0: float,
              note: str) -> RouteResult:
    """The result of a route that failed in some cell: no waypoints, infinitely long."""
    return RouteResult(cells=ssp.cells, cost=ssp.cost, waypoints=np.zeros((0, 3)),
                       length_m=math.inf, feasible=False, exits=exits, cell_results=results,
                       time_s=time.perf_counter() - t0, note=note)
