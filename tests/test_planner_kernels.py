"""The compiled planner kernels against plain numpy formulations of the same maths."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from planner.cell import CellProblem
from planner.cost import evaluate, fitness_world
from planner.distance import point_box_distance, segment_clearance
from planner.geometry import Box, boxes_to_arrays, heading_change_rad
from planner.kernels import warm
from planner.params import PlannerParams
from planner.pso_rrt import plan_cell
from planner.scenario import load_cell
from tests.datafiles import FIXTURES


def _numpy_evaluation(p: np.ndarray, problem: CellProblem, params: PlannerParams):
    """Eq. 4 and C1-C7 written with numpy over the whole batch (the kernels' reference)."""
    seg = np.diff(p, axis=1)
    seg_len = np.linalg.norm(seg, axis=2)
    length = seg_len.sum(axis=1)
    risk = np.zeros(len(p))
    for which, k in (("static", params.k5), ("sudden", params.k6)):
        lo, hi = problem.arrays(which)
        if lo.shape[0] and k:
            risk += k * (1.0 / np.maximum(point_box_distance(p, lo, hi), 1e-3)).sum(axis=(1, 2))
    cost = params.k3 * risk + params.k4 * length
    viol = np.zeros((len(p), 7))
    viol[:, 0] = np.maximum(seg_len - params.max_segment_m, 0).sum(1) + \
        (seg_len >= params.max_segment_m).sum(1) * 1e-9
    viol[:, 1] = np.maximum(length - params.max_length_m, 0) + \
        (length >= params.max_length_m) * 1e-9
    turn = heading_change_rad(seg[:, :-1], seg[:, 1:])
    if problem.arrival_dir is not None:
        arrival = np.asarray(problem.arrival_dir)
        turn = np.concatenate([heading_change_rad(arrival, seg[:, :1]), turn], axis=1)
    viol[:, 2] = np.maximum(turn - np.radians(params.max_turn_deg), 0).sum(1)
    pitch = np.arctan2(np.abs(seg[..., 2]), np.hypot(seg[..., 0], seg[..., 1]))
    viol[:, 3] = np.maximum(np.where(seg_len > 1e-9, pitch - np.radians(params.max_pitch_deg),
                                     0.0), 0).sum(1)
    b_lo, b_hi = problem.lo_hi_bounds
    viol[:, 4] = (np.maximum(b_lo - p, 0) + np.maximum(p - b_hi, 0)).sum(axis=(1, 2))
    m = problem.margin_m
    for col, which in ((5, "static"), (6, "sudden")):
        lo, hi = problem.arrays(which)
        if lo.shape[0]:
            clear = segment_clearance(p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3), lo,
                                      hi, m + 1e-9).reshape(len(p), -1)
            viol[:, col] = (np.maximum(m - clear, 0) + (clear <= m) * 1e-9).sum(1)
    return cost, length, viol


@pytest.mark.parametrize("arrival", [None, (1.0, -0.5, 0.2)])
def test_fitness_kernel_matches_numpy_on_random_swarms(arrival) -> None:
    rng = np.random.default_rng(11)
    static = [Box((40.0, 50.0, 0.0), (50.0, 50.0, 100.0)), Box((150.0, 125.0, 0.0),
                                                               (30.0, 30.0, 100.0))]
    sudden = [Box((100.0, 20.0, 10.0), (12.0, 12.0, 12.0))]
    problem = CellProblem(Box((0.0, 0.0, 0.0), (200.0, 200.0, 50.0)), static, sudden,
                          (5.0, 5.0, 5.0), (195.0, 195.0, 45.0), arrival_dir=arrival)
    params = PlannerParams()
    line = np.linspace(problem.start, problem.goal, 10)
    # Near-feasible swarms (small moves off the line) and wild ones (outside the cell,
    # inside boxes, sharp turns and climbs): every constraint is met by some, broken by some.
    paths = np.concatenate([line + rng.normal(0, 3, (200, 10, 3)),
                            rng.uniform(-20, 220, (200, 10, 3))])
    paths[:, 0], paths[:, -1] = problem.start, problem.goal
    ev = evaluate(paths, problem, params)
    cost, length, viol = _numpy_evaluation(paths, problem, params)
    assert np.allclose(ev.cost, cost, rtol=1e-12)
    assert np.allclose(ev.length_m, length, rtol=1e-12)
    assert np.allclose(ev.violation, viol, rtol=1e-9, atol=1e-12)
    assert np.array_equal(ev.feasible, ~np.any(viol > 0, axis=1))
    broken = (viol > 0).any(axis=0)
    assert broken.all() and (~(viol > 0)).any(axis=0).all()


def test_same_seed_same_path_on_the_table1_cell() -> None:
    problem, params = load_cell(FIXTURES / "paper_table1_cell.json")
    first = plan_cell(problem, params, np.random.default_rng(5))
    again = plan_cell(problem, params, np.random.default_rng(5))
    other = plan_cell(problem, params, np.random.default_rng(6))
    assert first.feasible and np.array_equal(first.waypoints, again.waypoints)
    assert first.history == again.history
    assert not np.array_equal(first.waypoints, other.waypoints)


def test_warm_runs_every_kernel() -> None:
    # Without the ahead-of-time build (a minute of C compiling; install time, not tests).
    assert warm(aot=False) in ("aot", "jit")


def test_box_arrays_are_what_the_kernels_take() -> None:
    lo, hi = boxes_to_arrays([Box((0.0, 0.0, 0.0), (1.0, 2.0, 3.0))])
    assert lo.flags.c_contiguous and hi.flags.c_contiguous and lo.dtype == np.float64


def test_the_aot_build_is_used_only_while_the_sources_match(tmp_path, monkeypatch) -> None:
    from planner.kernels import api

    stale = tmp_path / "stale.sha256"
    stale.write_text("0" * 64 + "\n")
    monkeypatch.setattr(api, "AOT_HASH", stale)
    assert api._aot() is None
    monkeypatch.setattr(api, "AOT_HASH", tmp_path / "missing.sha256")
    assert api._aot() is None


def test_aot_and_jit_kernels_give_the_same_answers() -> None:
    from planner.kernels import api

    if api.BUILD != "aot":  # `make test` builds it first; a test run alone builds it here
        warm()
        api = importlib.reload(api)
        assert api.BUILD == "aot", "adsb-bridge warm made no ahead-of-time build"
    jit = api._jit()
    problem, params = load_cell(FIXTURES / "paper_table1_cell.json")
    rng = np.random.default_rng(3)
    paths = np.ascontiguousarray(rng.uniform(-10, 210, (64, 10, 3)))
    outs = []
    for k in (api.kernels, jit):
        out = (np.empty(64), np.empty(64), np.empty((64, 7)), np.empty(64, bool), np.empty(64))
        k.fitness(paths, *fitness_world(problem, params), *out)
        clear = [k.segment_clear(*a, *b, *problem.arrays("all"), 2.0)
                 for a, b in zip(paths[:, 0].tolist(), paths[:, 1].tolist(), strict=True)]
        outs.append((out, clear))
    for a, b in zip(outs[0][0], outs[1][0], strict=True):
        assert np.array_equal(a, b)
    assert outs[0][1] == outs[1][1]
