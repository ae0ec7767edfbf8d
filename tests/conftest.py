"""Fixtures shared by several test modules."""

from __future__ import annotations

import numpy as np
import pytest

from planner.airspace import Airspace
from planner.geometry import Box
from planner.params import PlannerParams
from rpi.flight import plan_initial


@pytest.fixture(scope="module")
def two_cells():
    """Two cells side by side with one building in the first, and the route planned across."""
    air = Airspace(Box((0.0, 0.0, 0.0), (400.0, 200.0, 100.0)), (2, 1, 1),
                   (Box((90.0, 60.0, 0.0), (20.0, 80.0, 60.0)),))
    params = PlannerParams()
    route, _ = plan_initial(air, np.zeros(2, int), np.array([10.0, 100, 20]),
                            np.array([390.0, 100, 30]), params, np.random.default_rng(1))
    assert route.cells == [1, 2]
    return air, params, route


@pytest.fixture(scope="module")
def three_by_two():
    """A 3x2 airspace with no buildings and the route planned corner to corner, 1, 2, 3, 6."""
    air = Airspace(Box((0.0, 0.0, 0.0), (600.0, 400.0, 100.0)), (3, 2, 1))
    params = PlannerParams()
    start, goal = np.array([20.0, 20.0, 30.0]), np.array([580.0, 380.0, 30.0])
    route, _ = plan_initial(air, np.zeros(6, int), start, goal, params,
                            np.random.default_rng(1))
    return air, params, route, goal
