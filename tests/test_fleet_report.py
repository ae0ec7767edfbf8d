"""report.json and the figures of `adsb-bridge fleet`, from records whose answers are known:
two UAVs crossing at a known distance, counts decoded exactly or with a known error, tallies
on either side of the issue's targets."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import matplotlib.image as mpimg
import numpy as np
import pytest

from planner.airspace import Airspace, table3_airspace
from planner.sim import SimConfig, random_pairs, takeoff_times
from rpi.fleet.record import ErrorPool, FleetRecord
from rpi.fleet.report import (
    PAPER_UAVS,
    build_report,
    path_length_m,
    run_name,
    write_report,
)
from rpi.plots import plot_fleet, plot_fleet_capacity

Path3 = Callable[[float], np.ndarray | None]
N_CELLS = 4


def _line(p0: tuple[float, float, float], v: tuple[float, float, float], t0: float,
          t1: float) -> Path3:
    """A UAV flying from p0 at velocity v between t0 and t1 (None outside)."""
    def at(t: float) -> np.ndarray | None:
        if t < t0 or t > t1:
            return None
        return np.asarray(p0, float) + np.asarray(v, float) * (t - t0)
    return at


def _cell(p: np.ndarray) -> int:
    """A 2x2 grid of 50 m cells around the origin, numbered 0..3."""
    return int(p[0] >= 50) + 2 * int(p[1] >= 0)


def _record(paths: list[Path3], *, t_end: float = 20.0, margin_m: float = 2.0,
            window: bool = True, modes: tuple[str, ...] = ("ground",),
            decoded_bias: dict[str, int] | None = None, error_m: float = 3.0,
            heard: int = 1000, decoded: int = 970, sim_s: float = 20.0,
            wall_s: float = 10.0, speedup: float = 2.0, kept: float = 1.0) -> FleetRecord:
    """Fly `paths` at 1 Hz into a record: the decoded counts are the truth plus a bias per
    mode, each picture error is error_m; the tally and the times are given."""
    n = len(paths)
    starts = np.array([p(_first(p)) for p in paths])
    ends = np.array([p(_last(p, t_end)) for p in paths])
    rec = FleetRecord(icaos=[0xA10000 + 7 * i for i in range(n)], starts_m=starts,
                      goals_m=ends, takeoffs_s=np.array([_first(p) for p in paths]),
                      n_cells=N_CELLS, margin_m=margin_m, window=window, modes=modes)
    for i, p in enumerate(paths):
        rec.planned(i, _first(p), np.array([starts[i], ends[i]]), replan=False)
    bias = decoded_bias or {}
    for t in np.arange(0.0, t_end + 0.5, 1.0):
        pos = np.full((n, 3), np.nan)
        for i, p in enumerate(paths):
            q = p(float(t))
            if q is not None:
                pos[i] = q
        flying = ~np.isnan(pos).any(axis=1)
        truth = np.bincount([_cell(q) for q in pos[flying]], minlength=N_CELLS)
        dec: dict[str, np.ndarray] = {}
        for m in modes:
            c = np.clip(truth + bias.get(m, 0), 0, None).astype(float)
            dec[m] = c if m == "ground" else np.where(flying[:, None], c[None, :], np.nan)
        errs = {m: np.full(int(flying.sum()), error_m) for m in modes}
        rec.tick(float(t), true_pos_m=pos, true_counts=truth, decoded_counts=dec,
                 picture_errors_m=errs)
        for i, p in enumerate(paths):
            if flying[i] and p(float(t) + 1.0) is None:
                rec.landed(i, float(t))
        for m in modes:
            k = int(t + 1)
            rec.tally(float(t), m, heard=heard * k // int(t_end + 1),
                      decoded=decoded * k // int(t_end + 1))
    rec.sim_s, rec.wall_s = sim_s, wall_s
    rec.speedup, rec.vehicle_time_kept = speedup, kept
    return rec


def _first(p: Path3) -> float:
    return next(float(t) for t in np.arange(0.0, 1000.0, 1.0) if p(float(t)) is not None)


def _last(p: Path3, t_end: float) -> float:
    return max(float(t) for t in np.arange(0.0, t_end + 0.5, 1.0) if p(float(t)) is not None)


def _crossing(dz_m: float = 1.0, **kw) -> FleetRecord:
    """UAV 0 east along y=0, UAV 1 north along x=50, 5 m/s each, dz_m apart in height: both
    over (50, 0) at t=10 s, sqrt(50 + dz^2) m apart one second either side."""
    return _record([_line((0, 0, 50), (5, 0, 0), 0, 20),
                    _line((50, -50, 50 + dz_m), (0, 5, 0), 0, 20)], **kw)


@dataclass
class RunCost:
    """A runner's dataclass in the config (as the engine's per-run costs)."""

    cpu_s: float
    passes: int


def _target(report: dict, key: str) -> dict:
    return next(t for t in report["figures_to_reach"]["targets"] if t["id"] == key)


def test_crossing_pair_separation_and_conflicts() -> None:
    rep = build_report([_crossing(1.0)], {"uavs": 2})
    run = rep["runs"][0]
    sep = run["separation"]
    assert sep["min_m"] == pytest.approx(1.0)
    assert sep["t_s"] == 10.0 and sep["uavs"] == [0, 1]
    assert sep["icaos"] == ["A10000", "A10007"] and sep["below_margin"] is True
    assert sep["min_per_tick_m"][10] == pytest.approx(1.0)
    assert sep["min_per_tick_m"][9] == pytest.approx(np.sqrt(51.0))
    c = run["conflicts"]
    assert (c["samples"], c["encounters"], c["pairs"]) == (1, 1, 1)
    assert c["first"][0]["from_s"] == 10.0 and c["first"][0]["min_m"] == pytest.approx(1.0)
    assert _target(rep, "separation")["met"] is False


def test_separation_target_met_when_the_pair_keeps_the_margin() -> None:
    rep = build_report([_crossing(10.0)], {})
    assert rep["runs"][0]["separation"]["min_m"] == pytest.approx(10.0)  # at t = 10 s
    assert rep["runs"][0]["conflicts"]["samples"] == 0
    assert _target(rep, "separation")["met"] is True


def test_a_long_encounter_is_one_encounter() -> None:
    # Side by side 1 m apart for 11 s: 11 samples of one encounter.
    rec = _record([_line((0, 0, 50), (5, 0, 0), 0, 20), _line((50, 1, 50), (5, 0, 0), 10, 20)])
    c = build_report([rec], {})["runs"][0]["conflicts"]
    assert (c["samples"], c["encounters"], c["pairs"]) == (11, 1, 1)
    assert c["first"][0]["from_s"] == 10.0 and c["first"][0]["to_s"] == 20.0


def test_counts_decoded_as_the_truth_differ_by_zero() -> None:
    rec = _crossing(modes=("ground", "onboard"), decoded_bias={"onboard": 1})
    occ = build_report([rec], {})["runs"][0]["occupancy"]
    assert occ["true"]["peak"] == 2.0  # both in cell 3 (x >= 50, y >= 0) at t = 10 s
    g, o = occ["decoded"]["ground"], occ["decoded"]["onboard"]
    assert g["series"] == occ["true"]["series"]
    assert g["minus_true"] == {"mean": 0.0, "mean_abs": 0.0, "max_abs": 0.0}
    assert o["minus_true"]["mean"] == 1.0 and o["peak"] == 3.0
    assert occ["busy_from_s"] == 0.0 and occ["busy_to_s"] == 20.0
    assert len(occ["t_s"]) == 21 == len(occ["true"]["series"])
    # Fig. 13: UAV 0 crosses cells 2 and 3, UAV 1 cells 1 and 3, together in 3 at t = 10 s.
    cells = occ["per_cell"]
    assert cells["true"] == [0.0, 1.0, 1.0, 2.0] == cells["decoded"]["ground"]
    assert cells["decoded"]["onboard"] == [1.0, 2.0, 2.0, 3.0] and cells["cells_used"] == 3


def test_mean_over_the_busy_part_leaves_the_idle_ticks_out() -> None:
    # One UAV from t=5 to 15 in a 30 s run: one UAV in a cell over the 11 busy ticks.
    rec = _record([_line((0, 0, 50), (1, 0, 0), 5, 15)], t_end=30.0)
    occ = build_report([rec], {})["runs"][0]["occupancy"]
    assert occ["true"]["mean_busy"] == 1.0 and occ["true"]["peak"] == 1.0
    assert (occ["busy_from_s"], occ["busy_to_s"]) == (5.0, 15.0)


def test_squitters_picture_error_and_the_decoded_share_target() -> None:
    rep = build_report([_crossing(10.0, heard=2100, decoded=2016)], {})
    sq = rep["runs"][0]["squitters"]["ground"]
    assert (sq["heard"], sq["decoded"]) == (2100, 2016)
    assert sq["decoded_share"] == pytest.approx(0.96)
    assert len(sq["share"]) == 21 and np.nanmedian(sq["share"]) == pytest.approx(0.96)
    pe = rep["runs"][0]["picture_error_m"]["ground"]
    assert pe["positions"] == 42  # two UAVs, 21 ticks
    assert pe["median"] == pytest.approx(3.0, rel=0.025)
    assert pe["p95"] == pytest.approx(3.0, rel=0.025)
    t = _target(rep, "ground_decoded_share")
    assert t["met"] is True and t["runs"][0]["value"] == pytest.approx(0.96)
    missed = build_report([_crossing(10.0, heard=2100, decoded=1974)], {})  # 94 %
    assert _target(missed, "ground_decoded_share")["met"] is False
    assert missed["figures_to_reach"]["all_met"] is False


def test_real_time_target_applies_to_ground_only_runs_and_flips() -> None:
    # The value is the sim time the vehicles kept per wall second: speedup x their share.
    fast = build_report([_crossing(10.0, sim_s=300.0, wall_s=250.0, speedup=1.2)], {})
    t = _target(fast, "real_time")
    assert t["met"] is True and t["runs"][0]["value"] == pytest.approx(1.2)
    paced = build_report([_crossing(10.0, sim_s=300.0, wall_s=300.01, speedup=1.0,
                                    kept=0.995)], {})
    assert _target(paced, "real_time")["met"] is True  # the last loop pass is no loss
    slow = build_report([_crossing(10.0, sim_s=300.0, wall_s=300.0, speedup=1.0, kept=0.95)],
                        {})
    assert _target(slow, "real_time")["met"] is False
    assert slow["runs"][0]["kept_sim_per_wall"] == pytest.approx(0.95)
    assert slow["runs"][0]["sim_per_wall"] == pytest.approx(1.0)
    both = build_report([_crossing(10.0, modes=("ground", "onboard"))], {})
    assert _target(both, "real_time")["met"] is None  # no ground-only run measured it
    assert "real_time" in both["figures_to_reach"]["not_measured"]
    assert _target(fast, "ground_decoded_share")["at_paper_scale"] is (2 == PAPER_UAVS)


def test_memory_target_from_the_sampled_rss() -> None:
    flat, grows = _crossing(10.0), _crossing(10.0)
    for t in range(21):
        flat.memory(float(t), 200.0 + (t % 3))
        grows.memory(float(t), 200.0 + 10.0 * t)
    assert _target(build_report([flat], {}), "memory_flat")["met"] is True
    rep = build_report([grows], {})
    assert _target(rep, "memory_flat")["met"] is False
    assert rep["runs"][0]["memory"]["end_mib"] == 400.0
    unmeasured = build_report([_crossing(10.0)], {})
    assert _target(unmeasured, "memory_flat")["met"] is None


def test_per_uav_lengths_replans_and_times() -> None:
    rec = _crossing(10.0)
    replan = np.array([[25.0, 0, 50], [50, 10, 50], [100, 0, 50]])
    rec.planned(0, 5.0, replan, replan=True)
    u0 = build_report([rec], {})["runs"][0]["uavs"][0]
    assert u0["planned_length_m"] == pytest.approx(100.0)
    assert u0["replanned_length_m"] == pytest.approx(np.hypot(25, 10) + np.hypot(50, 10))
    assert u0["flown_length_m"] == pytest.approx(100.0)
    assert u0["replans"] == 1 and u0["replan_t_s"] == [5.0]
    assert (u0["takeoff_s"], u0["landed_s"], u0["time_to_goal_s"]) == (0.0, 20.0, 20.0)
    assert u0["icao"] == "A10000" and len(u0["flown_m"]) == 21
    assert path_length_m(None) == 0.0 and path_length_m(np.zeros((1, 3))) == 0.0


def test_start_goal_sets_group_uavs_that_share_them() -> None:
    paths = [_line((0, 0, 50), (5, 0, 0), t0, t0 + 10) for t0 in (0, 2)]
    paths.append(_line((300, 10, 60), (5, 0, 0), 0, 10))  # another set's start
    paths.append(_line((10, 0, 50), (5, 0, 0), 4, 14))  # the first set's next pad, 10 m off
    paths.append(_line((0, 0, 50), (0, 30, 0), 0, 10))  # the first set's start, another goal
    uavs = build_report([_record(paths)], {})["runs"][0]["uavs"]
    assert [u["set"] for u in uavs] == [0, 0, 1, 0, 2]


def test_report_json_round_trips(tmp_path) -> None:
    recs = [_crossing(1.0), _crossing(1.0, window=False, modes=("ground", "onboard"))]
    config = {"uavs": 2, "seed": 3, "out": tmp_path, "receivers": ("ground",),
              "cost": RunCost(np.float32(1.5), 7)}
    path = write_report(tmp_path / "out", recs, config)
    assert path.name == "report.json" and path.stat().st_mode & 0o777 == 0o644
    back = json.loads(path.read_text())
    assert back == json.loads(json.dumps(build_report(recs, config)))
    assert back["config"] == {"uavs": 2, "seed": 3, "out": str(tmp_path),
                              "receivers": ["ground"], "cost": {"cpu_s": 1.5, "passes": 7}}
    assert [r["name"] for r in back["runs"]] == ["window_on.ground",
                                                "window_off.ground+onboard"]
    assert not list((tmp_path / "out").glob(".report.*"))  # no temporary file left


def test_long_series_are_decimated_keeping_the_peak(monkeypatch) -> None:
    monkeypatch.setattr("rpi.fleet.report.MAX_SERIES", 100)
    rec = _record([_line((0, 0, 50), (0.1, 0, 0), 0, 400)], t_end=400.0)
    rec.true_max[321] = 7
    occ = build_report([rec], {})["runs"][0]["occupancy"]
    assert len(occ["true"]["series"]) <= 100 and max(occ["true"]["series"]) == 7
    assert len(occ["t_s"]) == len(occ["true"]["series"])


def test_bad_input_gives_clear_errors_or_empty_sections() -> None:
    with pytest.raises(ValueError, match="records"):
        build_report([], {})
    with pytest.raises(ValueError, match="records"):
        build_report([_crossing(), _crossing()], {})
    with pytest.raises(ValueError, match="config.out"):
        build_report([_crossing()], {"out": object()})
    empty = FleetRecord(icaos=[1, 2], starts_m=np.zeros((2, 3)), goals_m=np.ones((2, 3)),
                        takeoffs_s=np.zeros(2), n_cells=4, margin_m=2.0, window=True,
                        modes=("ground",))
    rep = build_report([empty], {})
    run = rep["runs"][0]
    assert run["ticks"] == 0 and run["occupancy"]["true"]["peak"] is None
    assert run["separation"]["min_m"] is None and run["conflicts"]["samples"] == 0
    assert run["squitters"]["ground"]["decoded_share"] is None
    assert run["picture_error_m"]["ground"]["median"] is None
    assert run["sim_per_wall"] is None and run["uavs"][0]["flown_length_m"] == 0.0
    assert rep["figures_to_reach"]["all_met"] is None
    json.dumps(rep, allow_nan=False)
    with pytest.raises(ValueError, match="mode"):
        empty.tally(1.0, "onboard", heard=1, decoded=1)


def test_error_pool_quantiles() -> None:
    pool = ErrorPool()
    assert np.isnan(pool.quantile(0.5))
    rng = np.random.default_rng(1)
    e = rng.uniform(0.0, 10.0, 20000)
    pool.add(e[:10000])
    pool.add(e[10000:])
    pool.add(np.array([np.nan]))
    assert pool.n == 20000
    assert pool.quantile(0.5) == pytest.approx(np.median(e), rel=0.025)
    assert pool.quantile(0.95) == pytest.approx(np.percentile(e, 95), rel=0.025)


def test_run_names() -> None:
    assert run_name(_crossing(window=False, modes=("onboard",))) == "window_off.onboard"


def _paper_fleet(window: bool, modes: tuple[str, ...] = ("ground",), n_uavs: int = 50,
                 seed: int = 1) -> tuple[FleetRecord, Airspace]:
    """planner.sim's Figs. 12-13 set-up (Table 3 airspace, 5 start/goal sets, take-offs over
    200 s, 5 m/s), each UAV on the straight line to its goal; the decoded counts miss a UAV
    now and then (onboard more often), the picture errors are a few metres."""
    rng = np.random.default_rng(seed)
    air = table3_airspace(rng)
    cfg = SimConfig(n_uavs=n_uavs)
    pairs = random_pairs(air, cfg.n_pairs, cfg.min_cells_apart, rng)
    takeoffs = takeoff_times(cfg, rng)
    starts = np.array([pairs[i % len(pairs)].start_m for i in range(n_uavs)])
    goals = np.array([pairs[i % len(pairs)].goal_m for i in range(n_uavs)])
    rec = FleetRecord(icaos=[0xA10000 + i for i in range(n_uavs)], starts_m=starts,
                      goals_m=goals, takeoffs_s=takeoffs, n_cells=air.n_cells, margin_m=2.0,
                      window=window, modes=modes)
    length = np.linalg.norm(goals - starts, axis=1)
    lands = takeoffs + length / cfg.speed_mps
    for i in range(n_uavs):
        rec.planned(i, takeoffs[i], np.linspace(starts[i], goals[i], 10), replan=False)
        if i % 3 == 0:
            mid = (starts[i] + goals[i]) / 2 + np.array([40.0, -40.0, 0.0])
            rec.planned(i, takeoffs[i] + 30, np.array([starts[i], mid, goals[i]]), replan=True)
    heard = dict.fromkeys(modes, 0)
    dec = dict.fromkeys(modes, 0)
    for t in np.arange(0.0, float(lands.max()) + 2.0, 1.0):
        f = np.clip((t - takeoffs) / np.maximum(lands - takeoffs, 1e-9), 0, 1)
        pos = starts + (goals - starts) * f[:, None]
        flying = (t >= takeoffs) & (t <= lands)
        pos[~flying] = np.nan
        truth = np.bincount(air.cells_of(pos[flying]) - 1, minlength=air.n_cells) \
            if flying.any() else np.zeros(air.n_cells, int)
        counts: dict[str, np.ndarray] = {}
        errs: dict[str, np.ndarray] = {}
        for m, miss in zip(modes, (0.03, 0.06), strict=False):
            c = truth - rng.binomial(truth, miss)
            counts[m] = c if m == "ground" else np.where(flying[:, None], c[None, :], np.nan)
            errs[m] = rng.gamma(2.0, 1.5, int(flying.sum()))
            n_sent = int(4.6 * flying.sum())
            heard[m] += n_sent
            dec[m] += n_sent - int(rng.binomial(n_sent, miss))
        rec.tick(float(t), true_pos_m=pos, true_counts=truth, decoded_counts=counts,
                 picture_errors_m=errs)
        for m in modes:
            rec.tally(float(t), m, heard=heard[m], decoded=dec[m])
        for i in np.flatnonzero(flying & (t + 1 > lands)):
            rec.landed(int(i), float(t))
    rec.sim_s, rec.wall_s = float(lands.max()), float(lands.max()) / 1.4
    return rec, air


def test_figures_are_written_and_show_something(tmp_path) -> None:
    on, air = _paper_fleet(True, n_uavs=20)  # 50 look the same, at twice the time
    off, _ = _paper_fleet(False, modes=("ground", "onboard"), n_uavs=20)
    paths = plot_fleet(tmp_path, [on, off], airspace=air)
    names = [p.name for p in paths]
    assert names == ["fleet_occupancy.png", "fleet_cells.png", "fleet_picture.png",
                     "fleet_separation.png",
                     "fleet_tracks_window_on_ground.png",
                     "fleet_tracks_window_off_ground_onboard.png"]
    for p in paths:
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 500, p.name
        # Non-trivial: many colours, and not a blank page (most pixels white at most).
        rgb = (img[..., :3] * 255).astype(np.uint32)
        packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
        assert len(np.unique(packed)) > 50, p.name
        assert np.mean(img[..., :3] < 0.99) > 0.02, p.name
    rep = build_report([on, off], {"uavs": 20})
    assert rep["runs"][0]["occupancy"]["true"]["peak"] >= 2


def test_figures_of_a_run_with_no_ticks(tmp_path) -> None:
    empty = FleetRecord(icaos=[1, 2], starts_m=np.zeros((2, 3)), goals_m=np.ones((2, 3)),
                        takeoffs_s=np.zeros(2), n_cells=4, margin_m=2.0, window=True,
                        modes=("ground", "onboard"))
    assert len(plot_fleet(tmp_path, [empty])) == 5
    with pytest.raises(ValueError, match="records"):
        plot_fleet(tmp_path, [])


def test_capacity_plot_has_both_modes(tmp_path) -> None:
    def point(share: float, age: float) -> dict[str, float]:
        return {"decoded_share": share, "age_median_s": age, "age_p95_s": 3 * age,
                "occupancy": 0.03}

    results = {n: {"ground": point(1 - n / 2000, 0.2 + n / 2000),
                   "onboard": point(1 - n / 1800, 0.2 + n / 1800)} for n in (10, 50, 200)}
    path = plot_fleet_capacity(tmp_path / "cap.png", results, 20.0)
    assert mpimg.imread(path).shape[1] > 800
    del results[50]["onboard"]["age_p95_s"]
    with pytest.raises(ValueError, match=r"results\[50\]\['onboard'\]: missing age_p95_s"):
        plot_fleet_capacity(tmp_path / "cap2.png", results, 20.0)


def test_a_close_pass_between_ticks_counts_in_the_next_tick() -> None:
    rec = FleetRecord(icaos=[1, 2], starts_m=np.zeros((2, 3)), goals_m=np.ones((2, 3)),
                      takeoffs_s=np.zeros(2), n_cells=1, margin_m=2.0, window=True,
                      modes=("ground",))

    def tick(t: float, gap_m: float) -> None:
        pos = np.array([[0.0, 0.0, 50.0], [gap_m, 0.0, 50.0]])
        rec.tick(t, true_pos_m=pos, true_counts=np.array([2]),
                 decoded_counts={"ground": np.array([2.0])},
                 picture_errors_m={"ground": np.array([1.0, 1.0])})

    tick(0.0, 30.0)
    rec.check_separation(0.5, np.array([[0.0, 0.0, 50.0], [1.5, 0.0, 50.0]]))
    tick(1.0, 30.0)
    tick(2.0, 30.0)
    sep = build_report([rec], {})["runs"][0]["separation"]
    assert sep["min_per_tick_m"] == [30.0, 1.5, 30.0]
    assert (sep["min_m"], sep["t_s"]) == (1.5, 0.5)
