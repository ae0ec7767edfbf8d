"""The route the service flies, re-planned: detours and SSP-window tails keep the 60 deg turn
limit where they join the rest of the route, and see obstacles within the margin of a cell."""

from __future__ import annotations

import numpy as np
import pytest

from planner.attraction import horizontal_turns_deg
from planner.collision import path_is_clear
from planner.geometry import Box
from planner.params import PlannerParams
from rpi.flight import _usable_sudden, avoid, window_reroute

LIMIT = PlannerParams().max_turn_deg + 1e-6


def _max_turn(route) -> float:
    return float(horizontal_turns_deg(route.waypoints()).max())


def _junction_turns(route) -> list[float]:
    turns = horizontal_turns_deg(route.waypoints())
    return [float(turns[o - 1]) for o in route.offsets()[1:]]


@pytest.fixture(scope="module")
def cell_two_fills_up(three_by_two):
    """A 3x2 route 1, 2, 3, 6 and counts that make SSP's window leave cell 2 out."""
    air, params, route, goal = three_by_two
    counts = np.zeros(6, int)
    counts[2 - 1] = 4
    return air, params, route, goal, counts


@pytest.mark.parametrize("where", ["after", "before"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_detour_at_a_cell_junction_keeps_the_turn_limit(two_cells, where, seed):
    air, params, route = two_cells
    wps = route.waypoints()
    j = route.offsets()[1]  # the junction between the cells
    # A box on the segment just after (or just before) the junction: the detour starts (or
    # ends) at the junction point and must turn from (into) the other cell's path there.
    a, b = (wps[j], wps[j + 1]) if where == "after" else (wps[j - 1], wps[j])
    centre = a + 0.6 * (b - a) if where == "after" else a + 0.4 * (b - a)
    box = Box(tuple(centre - 4.0), (8.0, 8.0, 8.0))
    assert not path_is_clear(wps, [box], params.margin_m)
    assert _max_turn(route) <= LIMIT
    new, info = avoid(route, air, 1, None, "bird", box, [], params,
                      np.random.default_rng(seed))
    assert info is not None
    assert path_is_clear(new.waypoints(), [box, *air.static], params.margin_m)
    assert max(_junction_turns(new)) <= LIMIT, info.note
    assert _max_turn(new) <= LIMIT, info.note


def test_window_reroute_tail_keeps_the_turn_where_it_joins(cell_two_fills_up):
    air, params, route, goal, counts = cell_two_fills_up
    for k in (3, 8):  # re-routed from waypoints in cell 1; at 8 the tail must turn north
        new = window_reroute(route, air, k, counts, goal, params, np.random.default_rng(k))
        assert new is not None and 2 not in new.cells
        w_old, w_new = route.waypoints(), new.waypoints()
        np.testing.assert_array_equal(w_new[:k + 1], w_old[:k + 1])
        turns = horizontal_turns_deg(w_new)
        assert turns[k - 1] <= LIMIT  # at the join: from the segment flown into the tail
        assert turns.max() <= LIMIT


def test_window_reroute_plans_the_tail_around_sudden_obstacles(cell_two_fills_up):
    air, params, route, goal, counts = cell_two_fills_up
    traffic = {"4840D6": Box((150.0, 250.0, 0.0), (40.0, 60.0, 100.0))}
    blind = window_reroute(route, air, 2, counts, goal, params, np.random.default_rng(3))
    assert blind is not None and not path_is_clear(blind.waypoints()[2:],
                                                   list(traffic.values()), params.margin_m)
    new = window_reroute(route, air, 2, counts, goal, params, np.random.default_rng(3),
                         traffic)
    assert new is not None
    assert path_is_clear(new.waypoints()[2:], list(traffic.values()), params.margin_m)


def test_usable_sudden_sees_a_box_just_outside_the_face_within_the_margin():
    cell = Box((0.0, 0.0, 0.0), (200.0, 200.0, 100.0))
    p0, p1 = np.array([10.0, 10.0, 10.0]), np.array([190.0, 190.0, 50.0])
    near = Box((201.0, 50.0, 0.0), (20.0, 20.0, 20.0))  # 1 m beyond x = 200
    far = Box((203.0, 50.0, 0.0), (20.0, 20.0, 20.0))  # 3 m beyond: outside the 2 m margin
    on_end = Box((185.0, 185.0, 45.0), (10.0, 10.0, 10.0))
    assert _usable_sudden([near, far, on_end], cell, p0, p1, 2.0) == [near]


def test_mission_check_after_reconnect_judges_params_as_the_upload_verify_does(two_cells):
    from dataclasses import replace

    from rpi.flight import mission_differences, route_mission
    from rpi.scenario import DEMO_ORIGIN

    _, _, route = two_cells
    sent, _ = route_mission(route, DEMO_ORIGIN, frame="relative", end="land", home_item=True)
    sent = [replace(it, param2=2.0) if it.seq >= 2 else it for it in sent]  # accept. radius
    # ArduPilot Copter keeps only NAV_WAYPOINT param1 and returns its own home at seq 0.
    got = [replace(it, param2=0.0) for it in sent]
    got[0] = replace(got[0], x=got[0].x + 12345)
    assert mission_differences(sent, got, is_px4=False, is_ardupilot=True) == []
    other = mission_differences(sent, got, is_px4=False, is_ardupilot=False)
    assert other and all("param2" in d for d in other)
    moved = list(got)
    moved[3] = replace(moved[3], y=moved[3].y + 50)
    assert any("position" in d for d in mission_differences(sent, moved, is_px4=False,
                                                              is_ardupilot=True))


def test_a_lane_that_admits_no_route_falls_back_to_the_centre_lane() -> None:
    """UAV 2 of the 50-UAV fleet (seed 1): in its lane no path leaves cell 3 within the turn
    limit; plan_initial flies it in the centre lane rather than not at all."""
    import dataclasses

    from planner.route import RouteScenario, plan_route
    from rpi.fleet.node import node_config
    from rpi.fleet.scenario import build_scenario
    from rpi.flight import plan_initial
    from rpi.service import Service

    scn = build_scenario(50, 1)
    cfg = node_config(scn, 2, seed=1, vehicle_port=1, broadcast_port=None, window=True,
                      plan_after_s=2.0)
    svc = Service(cfg, static=list(scn.airspace.static))
    assert (svc.params.lane_right_m, svc.params.lane_up_m) != (0.0, 0.0)
    counts = np.zeros(scn.airspace.n_cells)
    lane = RouteScenario(svc.airspace, counts, scn.starts_m[2], scn.goals_m[2], svc.params)
    assert not plan_route(lane, svc._rng("plan")).feasible  # what the fallback is for
    route, _ = plan_initial(svc.airspace, counts, scn.starts_m[2], scn.goals_m[2], svc.params,
                            svc._rng("plan"))
    centre = dataclasses.replace(svc.params, lane_right_m=0.0, lane_up_m=0.0)
    again = plan_route(dataclasses.replace(lane, params=centre), svc._rng("plan"))
    assert again.feasible and route.cells == again.cells
