"""The sliding window of 4 cells and the attraction mechanism."""

from __future__ import annotations

import numpy as np
import pytest

from planner.airspace import Airspace
from planner.attraction import (
    NoExitError,
    direction_changes,
    exit_point,
    exit_region,
    moves,
)
from planner.geometry import Box
from planner.ssp import plan_ssp
from planner.window import WINDOW_CELLS, slide, windows_along

BOUNDS = Box((0.0, 0.0, 0.0), (1000.0, 1000.0, 250.0))


def grid(static: tuple[Box, ...] = ()) -> Airspace:
    return Airspace(BOUNDS, (5, 5, 5), static)


def test_slide_replans_with_live_counts_and_windows_four_cells():
    a = grid()
    costs = np.zeros(125)
    first = slide(a.cells, costs, 1, 5)
    assert first.route == [1, 2, 3, 4, 5] and first.window == [1, 2, 3, 4] and first.replanned
    # Entering SA2, a UAV now sits in SA3: the DP detours via SA7.
    busy = costs.copy()
    busy[2] = 0.99
    second = slide(a.cells, busy, 2, 10, previous_route=[1, 2, 3, 4, 5, 10])
    assert second.replanned
    assert 3 not in second.route and second.route[0] == 2 and second.route[-1] == 10
    assert len(second.window) == WINDOW_CELLS


def test_slide_keeps_route_when_fewer_than_four_cells_remain():
    a = grid()
    busy = np.zeros(125)
    busy[3] = 5.0  # SA4 is now crowded, but from SA3 only SA3, SA4, SA5 remain
    held = [1, 2, 3, 4, 5]
    kept = slide(a.cells, busy, 3, 5, previous_route=held)
    assert kept.route == [3, 4, 5] and kept.window == [3, 4, 5] and not kept.replanned
    # With four cells left it still re-plans.
    again = slide(a.cells, busy, 2, 5, previous_route=held)
    assert again.replanned


def test_slide_replans_when_off_the_held_route():
    a = grid()
    step = slide(a.cells, np.zeros(125), 7, 9, previous_route=[1, 2, 3])
    assert step.replanned and step.route == [7, 8, 9]


def test_windows_along_a_fixed_route():
    assert windows_along([1, 2, 3, 4, 5, 10]) == [
        [1, 2, 3, 4],
        [2, 3, 4, 5],
        [3, 4, 5, 10],
        [4, 5, 10],
        [5, 10],
        [10],
    ]
    with pytest.raises(ValueError, match="window length"):
        slide((5, 5, 5), np.zeros(125), 1, 5, length=0)


def test_moves_and_direction_changes():
    a = grid()
    assert moves(a, [1, 2, 7, 32]) == [(0, 1), (1, 1), (2, 1)]
    assert direction_changes(moves(a, [1, 2, 7, 32])) == 2
    assert direction_changes(moves(a, [1, 2, 3, 8])) == 1
    assert direction_changes(moves(a, [1, 2, 3, 4])) == 0
    with pytest.raises(ValueError, match="not face neighbours"):
        moves(a, [1, 3])


def test_no_change_allows_the_whole_face():
    a = grid()
    r = exit_region(a, [1, 2, 3, 4])
    assert r.axis == 0
    assert r.lo.tolist() == [200, 0, 0] and r.hi.tolist() == [200, 200, 50]


def test_one_change_gives_the_half_toward_it():
    a = grid()
    r = exit_region(a, [1, 2, 3, 8])  # x, x, then +y
    assert r.lo.tolist() == [200, 100, 0] and r.hi.tolist() == [200, 200, 50]
    # Toward -y, on a face crossed westward.
    down = exit_region(a, [8, 7, 2])  # -x then -y
    assert down.lo.tolist() == [400, 200, 0] and down.hi.tolist() == [400, 300, 50]


def test_two_changes_give_the_quadrant_toward_them():
    a = grid()
    r = exit_region(a, [1, 2, 7, 32])  # +x, +y, +z
    assert r.lo.tolist() == [200, 100, 25] and r.hi.tolist() == [200, 200, 50]
    assert r.area_m2 == pytest.approx(200 * 50 / 4)
    # x, y, x: two changes but only one in-plane axis, so a half.
    r2 = exit_region(a, [1, 2, 7, 8])
    assert r2.area_m2 == pytest.approx(200 * 50 / 2)


def test_exit_point_lies_in_the_region_and_is_the_next_entry():
    a = grid()
    route = plan_ssp(a.cells, np.zeros(125), 1, 125).cells
    prev_exit = None
    for window in windows_along(route)[:-1]:
        p = exit_point(a, window)
        r = exit_region(a, window)
        assert np.all(p >= r.lo - 1e-9) and np.all(p <= r.hi + 1e-9)
        # On the shared face, so inside (the closed boxes of) both cells.
        assert a.cell_box(window[0]).contains(p) and a.cell_box(window[1]).contains(p)
        assert prev_exit is None or not np.allclose(p, prev_exit)
        prev_exit = p
    no_pull = exit_point(a, [1, 2, 7, 32], attraction=False)
    assert no_pull.tolist() == [200, 100, 25]  # the face centre
    assert exit_point(a, [1, 2, 7, 32]).tolist() == [200, 150, 37.5]  # the quadrant centre


def test_a_lane_moves_the_exit_right_of_travel_and_up_within_the_region():
    a = grid()
    window = [1, 2, 7, 32]  # +x (east) into cell 2: right of travel is south
    centre = exit_point(a, window)
    lane = exit_point(a, window, lane_right_m=12.0, lane_up_m=-6.0)
    assert lane.tolist() == [200, centre[1] - 12.0, centre[2] - 6.0]  # off the 21-point grid
    back = exit_point(a, [2, 1, 6], lane_right_m=12.0)  # west: right of travel is north
    assert back[1] == pytest.approx(exit_point(a, [2, 1, 6])[1] + 12.0)
    # Members of one set, each in its own lane: every exit is its own, and in the region.
    r = exit_region(a, window)
    pts = [exit_point(a, window, lane_right_m=rm, lane_up_m=um)
           for rm in (4.0, 12.0, 20.0) for um in (-6.0, 0.0, 6.0)]
    assert min(np.linalg.norm(p - q) for i, p in enumerate(pts) for q in pts[:i]) >= 6.0
    assert all(np.all(p >= r.lo - 1e-9) and np.all(p <= r.hi + 1e-9) for p in pts)
    # Down through a floor, then east: right of that east move (south), "up" is ahead (east),
    # so the lanes keep the order they have on the walls before and after.
    floor = [32, 7, 8]
    moved = exit_point(a, floor, lane_right_m=10.0, lane_up_m=5.0) - exit_point(a, floor)
    assert moved.tolist() == [5.0, -10.0, 0.0]
    far = exit_point(a, window, lane_right_m=500.0)  # kept inside the region's inset
    assert far[1] == pytest.approx(r.lo[1] + 5.0)


def test_exit_point_steps_around_a_building_on_the_face():
    tower = Box((190.0, 140.0, 0.0), (20.0, 20.0, 100.0))
    a = grid((tower,))
    p = exit_point(a, [1, 2, 7, 32])
    assert not tower.contains(p, margin_m=2.0)
    assert p[1] >= 100 and p[2] >= 25  # still in the quadrant


def test_exit_point_reports_a_blocked_face():
    wall = Box((150.0, 0.0, 0.0), (100.0, 200.0, 50.0))
    with pytest.raises(NoExitError, match="cell 1 into cell 2"):
        exit_point(grid((wall,)), [1, 2])


def test_exit_point_prefers_a_heading_within_the_turn_limit():
    a = grid()
    # Descending through SA76 (layer 4) into SA51: the bottom face. Arriving over the cell's
    # centre heading east, the pitch rule alone picks a point behind the UAV.
    entry = np.array([100.0, 100.0, 200.0])
    before = np.array([40.0, 100.0, 200.0])
    plain = exit_point(a, [76, 51, 26], entry=entry, max_pitch_deg=45.0)
    turned = exit_point(a, [76, 51, 26], entry=entry, max_pitch_deg=45.0,
                        heading_from=before, max_turn_deg=60.0)
    for p in (plain, turned):
        assert p[2] == 150.0
        horiz = np.hypot(*(p - entry)[:2])
        assert abs(p[2] - entry[2]) <= 0.8 * horiz  # pitch rule
    def heading(p):
        d = p - entry
        return abs(np.degrees(np.arctan2(d[1], d[0])))

    assert heading(plain) > 60.0
    assert heading(turned) <= 60.0 + 1e-9


def test_horizontal_turns():
    from planner.attraction import horizontal_turns_deg

    pts = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [10, 10, 10], [0, 10, 10]], float)
    assert horizontal_turns_deg(pts).tolist() == pytest.approx([90.0, 0.0, 0.0])
