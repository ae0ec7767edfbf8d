"""report.json of `adsb-bridge fleet`: what each run measured, and the issue's figures to reach.

Pure functions of the runs' `FleetRecord`s (`build_report`) and one writer (`write_report`).
A run is one record: the sliding window on or off, with one or more receiver modes. Every
number is computed from the record; the targets' thresholds are the issue's (14), named below.
NaN and infinities (a quantity that was never measured) are written as null.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rpi.fleet.record import FleetRecord, UavTrack

SCHEMA = "adsb-bridge fleet report 1"
REPORT_NAME = "report.json"
# Issue 14's figures to reach.
TARGET_GROUND_DECODED_SHARE = 0.95
# The fleet's clock is the wall clock times --speedup, so sim/wall is the speedup by
# construction; what can fall behind is the vehicles (a starved vehicle thread loses the time
# it was stalled over 0.5 s). Real time is kept when speedup x the share the vehicles kept is
# at least this: 1 % for the boot steps and stalls of fifty threads on one interpreter.
TARGET_SIM_PER_WALL = 0.99
TARGET_MEMORY_GROWTH = 0.10  # RSS at the end at most 10 % over the run's midpoint
PAPER_UAVS = 50
MAX_SERIES = 3600  # longer time series are decimated (block max / block median) to this
MAX_TRACK_POINTS = 200  # flown tracks in the JSON are thinned to this many samples
FIRST_CONFLICTS = 10  # conflict encounters listed in full


def run_name(record: FleetRecord) -> str:
    """`window_on.ground`, `window_off.ground+onboard`, ..."""
    return f"window_{'on' if record.window else 'off'}." + "+".join(record.modes)


def build_report(records: Sequence[FleetRecord], config: dict[str, Any]) -> dict[str, Any]:
    """The report of one `adsb-bridge fleet` invocation: its options, each run, the targets."""
    if not records:
        raise ValueError("records: a fleet report needs at least one run, got none")
    names = [run_name(r) for r in records]
    if len(set(names)) != len(names):
        raise ValueError(f"records: two runs share a set-up ({', '.join(names)})")
    runs = [run_report(r) for r in records]
    return {"schema": SCHEMA, "config": json_ready(dict(config), "config"),
            "runs": json_ready(runs),
            "figures_to_reach": json_ready(figures_to_reach(records, runs))}


def run_report(record: FleetRecord) -> dict[str, Any]:
    """One run's sections (see docs/fleet.md for each key)."""
    sim_per_wall = record.sim_s / record.wall_s if record.wall_s > 0 else float("nan")
    uavs = [uav_report(u, i, record) for i, u in enumerate(record.uavs)]
    landed = sum(1 for u in record.uavs if u.landed_s is not None)
    return {
        "name": run_name(record), "window": record.window, "modes": list(record.modes),
        "n_uavs": len(record.uavs), "n_cells": record.n_cells, "margin_m": record.margin_m,
        "ticks": len(record.t_s), "sim_s": record.sim_s, "wall_s": record.wall_s,
        "sim_per_wall": sim_per_wall, "cpu_s": record.cpu_s, "landed": landed,
        "speedup": record.speedup, "vehicle_time_kept": record.vehicle_time_kept,
        "kept_sim_per_wall": record.speedup * record.vehicle_time_kept,
        "occupancy": occupancy(record),
        "squitters": squitters(record),
        "picture_error_m": picture_error(record),
        "separation": separation(record),
        "conflicts": conflicts(record),
        "memory": memory(record),
        "in_flight_updates": in_flight_updates(record),
        "uavs": uavs,
    }


def in_flight_updates(record: FleetRecord) -> dict[str, Any]:
    """How long the in-flight updates took (sim s; the vehicle holds on its route meanwhile):
    their number, median, 95th percentile and longest."""
    took = np.array([d for u in record.uavs for _, d in u.updates_s], float)
    if not took.size:
        return {"count": 0, "median_s": None, "p95_s": None, "max_s": None}
    return {"count": int(took.size), "median_s": float(np.median(took)),
            "p95_s": float(np.percentile(took, 95)), "max_s": float(took.max())}


# --- max UAVs per cell over time (Figs. 12-13) ---------------------------------------------

def busy_mask(record: FleetRecord) -> np.ndarray:
    """The ticks from the first with a UAV in the air to the last (the busy part of the run)."""
    n = len(record.t_s)
    flying = np.asarray(record.airborne[:n], int) if len(record.airborne) >= n \
        else np.asarray(record.true_max, int)
    on = np.flatnonzero(flying > 0)
    mask = np.zeros(n, bool)
    if on.size:
        mask[on[0]:on[-1] + 1] = True
    return mask


def occupancy(record: FleetRecord) -> dict[str, Any]:
    """Max UAVs in any one cell at each tick, from the truth and from each mode's decoded
    counts: peak, mean over the busy part, the series, and decoded minus truth."""
    t = np.asarray(record.t_s, float)
    busy = busy_mask(record)
    truth = np.asarray(record.true_max, float)
    out: dict[str, Any] = {"t_s": _decimate(t, len(t), "first"),
                           "busy_from_s": float(t[busy][0]) if busy.any() else None,
                           "busy_to_s": float(t[busy][-1]) if busy.any() else None,
                           "true": _series_summary(truth, busy), "decoded": {},
                           "per_cell": per_cell(record)}
    for m in record.modes:
        dec = np.asarray(record.decoded_max[m], float)
        summary = _series_summary(dec, busy)
        diff = dec - truth if len(dec) == len(truth) else np.array([])
        d = diff[busy] if diff.size else diff
        summary["minus_true"] = {
            "mean": _mean(d), "mean_abs": _mean(np.abs(d)),
            "max_abs": float(np.max(np.abs(d))) if d.size else None}
        out["decoded"][m] = summary
    return out


def per_cell(record: FleetRecord) -> dict[str, Any]:
    """Fig. 13: the most UAVs seen at once in each cell over the run (cell n at index n-1),
    from the truth and from each mode's decoded counts, and the cells some UAV entered."""
    true = np.asarray(record.true_max_per_cell, float)
    return {"true": true.tolist(), "cells_used": int(np.count_nonzero(true)),
            "decoded": {m: np.asarray(record.decoded_max_per_cell[m], float).tolist()
                        for m in record.modes}}


def _series_summary(v: np.ndarray, busy: np.ndarray) -> dict[str, Any]:
    b = v[busy] if len(v) == len(busy) else v
    return {"peak": float(np.max(v)) if v.size else None, "mean_busy": _mean(b),
            "series": _decimate(v, len(v), "max")}


# --- squitters and the traffic picture -----------------------------------------------------

def squitters(record: FleetRecord) -> dict[str, Any]:
    """Per mode: squitters heard and decoded, the share, and the share per tick interval when
    the runner tallied them over time (`FleetRecord.tally`)."""
    out = {}
    for m in record.modes:
        s = record.squitters[m]
        rows = record.squitter_t.get(m, [])
        out[m] = {"heard": s.heard, "decoded": s.decoded, "decoded_share": s.decoded_share,
                  **share_over_time(rows)}
    return out


def share_over_time(rows: Sequence[tuple[float, int, int]]) -> dict[str, list]:
    """The decoded share in each interval between cumulative tallies (NaN: nothing heard)."""
    if not rows:
        return {"t_s": [], "share": []}
    t = np.array([r[0] for r in rows], float)
    heard = np.diff(np.array([0] + [r[1] for r in rows], float))
    dec = np.diff(np.array([0] + [r[2] for r in rows], float))
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(heard > 0, dec / np.where(heard > 0, heard, 1), np.nan)
    return {"t_s": _decimate(t, len(t), "first"), "share": _decimate(share, len(t), "median")}


def picture_error(record: FleetRecord) -> dict[str, Any]:
    """Per mode: the horizontal error of every position in the traffic pictures against the
    truth, pooled over the run (median, 95th percentile), and each tick's median."""
    out = {}
    for m in record.modes:
        pool = record.picture_error_pool[m]
        per_tick = np.asarray(record.picture_error_m[m], float)
        p95 = np.asarray(record.picture_error_p95_m[m], float)
        out[m] = {"positions": pool.n, "median": pool.quantile(0.5), "p95": pool.quantile(0.95),
                  "median_per_tick": _decimate(per_tick, len(per_tick), "median"),
                  "p95_per_tick": _decimate(p95, len(p95), "max")}
    return out


# --- separation and conflicts --------------------------------------------------------------

def separation(record: FleetRecord) -> dict[str, Any]:
    """The closest any two flying UAVs came, when, and which two."""
    at = record.min_separation_at
    pair = None if at is None else [at[1], at[2]]
    per_tick = np.asarray(record.separation_t_m, float)
    return {"min_m": record.min_separation_m if at is not None else None,
            "t_s": None if at is None else at[0], "uavs": pair,
            "icaos": None if at is None else [_hex(record.uavs[i].icao) for i in pair or []],
            "margin_m": record.margin_m,
            "below_margin": None if at is None else record.min_separation_m < record.margin_m,
            "min_per_tick_m": _decimate(per_tick, len(per_tick), "min")}


def conflicts(record: FleetRecord) -> dict[str, Any]:
    """Samples closer than the margin, grouped into encounters (one pair on consecutive
    ticks), the first few listed."""
    dt = _tick_s(record)
    enc: list[dict[str, Any]] = []
    open_: dict[tuple[int, int], dict[str, Any]] = {}
    for c in sorted(record.conflicts, key=lambda c: c.t_s):
        key = (min(c.uav_a, c.uav_b), max(c.uav_a, c.uav_b))
        e = open_.get(key)
        if e is not None and c.t_s - e["to_s"] <= 1.5 * dt:
            e["to_s"] = c.t_s
            e["samples"] += 1
            if c.distance_m < e["min_m"]:
                e["min_m"], e["where_m"] = c.distance_m, _rounded(np.asarray(c.where_m))
            continue
        e = {"uavs": list(key), "icaos": [_hex(record.uavs[k].icao) for k in key],
             "from_s": c.t_s, "to_s": c.t_s, "samples": 1, "min_m": c.distance_m,
             "where_m": _rounded(np.asarray(c.where_m))}
        open_[key] = e
        enc.append(e)
    return {"samples": len(record.conflicts), "encounters": len(enc),
            "pairs": len({tuple(e["uavs"]) for e in enc}), "first": enc[:FIRST_CONFLICTS]}


def memory(record: FleetRecord) -> dict[str, Any]:
    """Resident memory over the run (when the runner sampled it): start, midpoint, end."""
    if not record.rss_t:
        return {"samples": 0}
    t = np.array([r[0] for r in record.rss_t])
    rss = np.array([r[1] for r in record.rss_t])
    mid = int(np.searchsorted(t, (t[0] + t[-1]) / 2))
    mid = min(mid, len(t) - 1)
    return {"samples": len(t), "start_mib": float(rss[0]), "mid_mib": float(rss[mid]),
            "end_mib": float(rss[-1]), "peak_mib": float(rss.max()),
            "growth_second_half": float(rss[-1] / rss[mid] - 1.0) if rss[mid] > 0 else None}


# --- per UAV -------------------------------------------------------------------------------

def uav_report(u: UavTrack, index: int, record: FleetRecord) -> dict[str, Any]:
    """One UAV: its set, when it flew, its routes' and track's lengths, its re-plans."""
    flown = np.asarray(u.flown_m, float).reshape(-1, 3)
    first = u.flown_t_s[0] if u.flown_t_s else None
    last = u.replans[-1][1] if u.replans else None
    return {
        "uav": index, "icao": _hex(u.icao), "set": start_goal_sets(record)[index],
        "start_m": u.start_m.tolist(), "goal_m": u.goal_m.tolist(),
        "takeoff_s": u.takeoff_s, "first_airborne_s": first, "landed_s": u.landed_s,
        "time_to_goal_s": None if u.landed_s is None else u.landed_s - u.takeoff_s,
        "replans": len(u.replans), "replan_t_s": [t for t, _ in u.replans],
        "avoidance_manoeuvres": u.avoidance_manoeuvres, "traffic_reports": u.traffic_reports,
        "modes": [[round(t, 1), m, "avoidance" if by else "command"] for t, m, by in u.modes],
        "updates_s": [[round(t, 1), round(d, 2)] for t, d in u.updates_s],
        "planned_length_m": path_length_m(u.planned_m) if u.planned_m is not None else None,
        "replanned_length_m": path_length_m(last) if last is not None else None,
        "flown_length_m": path_length_m(flown),
        "straight_line_m": float(np.linalg.norm(u.goal_m - u.start_m)),
        "planned_m": _rounded(u.planned_m),
        "replanned_m": [_rounded(wp) for _, wp in u.replans],
        "flown_m": _rounded(_thin(flown, MAX_TRACK_POINTS)),
        "flown_t_s": np.round(_thin(np.asarray(u.flown_t_s, float), MAX_TRACK_POINTS),
                              1).tolist(),
    }


SET_RADIUS_M = 50.0  # the pads of one set lie within a few 10 m rings of its start and goal


def start_goal_sets(record: FleetRecord) -> list[int]:
    """Each UAV's start/goal set, numbered from 0 in order of first use. UAVs of one set take
    off from pads around one start point and land on pads around one goal point, so a UAV
    joins the first set whose first UAV starts and ends within SET_RADIUS_M of its own."""
    firsts: list[tuple[np.ndarray, np.ndarray]] = []
    out = []
    for u in record.uavs:
        for k, (s0, g0) in enumerate(firsts):
            if (np.linalg.norm(u.start_m - s0) <= SET_RADIUS_M
                    and np.linalg.norm(u.goal_m - g0) <= SET_RADIUS_M):
                out.append(k)
                break
        else:
            out.append(len(firsts))
            firsts.append((u.start_m, u.goal_m))
    return out


def path_length_m(wp: np.ndarray | None) -> float:
    """Length of a polyline of (k, 3) points (0 for fewer than two)."""
    if wp is None:
        return 0.0
    p = np.asarray(wp, float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


# --- the figures to reach ----------------------------------------------------------

def figures_to_reach(records: Sequence[FleetRecord], runs: Sequence[dict[str, Any]]
                     ) -> dict[str, Any]:
    """Each issue-14 target, each run's value against it, and whether it was met (None: no run
    measured it). A target is met when every run it applies to meets it."""
    ground = [(rec, r) for rec, r in zip(records, runs, strict=True) if "ground" in rec.modes]
    ground_only = [(rec, r) for rec, r in ground if tuple(rec.modes) == ("ground",)]
    targets = [
        _target("ground_decoded_share",
                f">= {TARGET_GROUND_DECODED_SHARE:.0%} of squitters decoded by the ground "
                "receiver", TARGET_GROUND_DECODED_SHARE, ">=",
                [(r, r["squitters"]["ground"]["decoded_share"]) for _, r in ground]),
        _target("separation", "no pair closer than the planner's margin",
                records[0].margin_m, ">=",
                [(r, r["separation"]["min_m"]) for r in runs],
                thresholds=[rec.margin_m for rec in records]),
        _target("real_time", f"the vehicles kept >= {TARGET_SIM_PER_WALL:g} sim s a wall second "
                "(speedup x their share of the clock) with --receivers ground",
                TARGET_SIM_PER_WALL, ">=",
                [(r, r["kept_sim_per_wall"]) for _, r in ground_only]),
        _target("memory_flat", "memory flat over the run: RSS at the end at most "
                f"{TARGET_MEMORY_GROWTH:.0%} over the run's midpoint", TARGET_MEMORY_GROWTH, "<=",
                [(r, r["memory"].get("growth_second_half")) for r in runs
                 if r["memory"]["samples"]]),
    ]
    verdicts = [t["met"] for t in targets if t["met"] is not None]
    return {"all_met": all(verdicts) if verdicts else None,
            "not_measured": [t["id"] for t in targets if t["met"] is None],
            "targets": targets}


def _target(key: str, text: str, threshold: float, op: str,
            values: Sequence[tuple[dict[str, Any], float | None]],
            thresholds: Sequence[float] | None = None) -> dict[str, Any]:
    rows = []
    for k, (run, v) in enumerate(values):
        th = thresholds[k] if thresholds is not None else threshold
        ok = None if v is None or not math.isfinite(v) else (v >= th if op == ">=" else v <= th)
        rows.append({"run": run["name"], "n_uavs": run["n_uavs"], "value": v,
                     "threshold": th, "met": ok})
    met = [r["met"] for r in rows]
    verdict = None if not rows or any(m is None for m in met) else all(met)
    return {"id": key, "target": text, "threshold": threshold, "compare": op,
            "at_paper_scale": all(r["n_uavs"] == PAPER_UAVS for r in rows) if rows else None,
            "met": verdict, "runs": rows}


# --- writing -------------------------------------------------------------------------------

def write_report(out_dir: str | Path, records: Sequence[FleetRecord],
                 config: dict[str, Any]) -> Path:
    """Write report.json into out_dir, atomically (a temporary file renamed over it)."""
    return save_report(out_dir, build_report(records, config))


def save_report(out_dir: str | Path, report: dict[str, Any]) -> Path:
    """A built report (perhaps with the runner's extras added) as out_dir/report.json,
    atomically: a temporary file renamed over it."""
    text = json.dumps(report, indent=1, allow_nan=False)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / REPORT_NAME
    fd, tmp = tempfile.mkstemp(prefix=".report.", suffix=".tmp", dir=out)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the report is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# --- helpers -------------------------------------------------------------------------------

def _tick_s(record: FleetRecord) -> float:
    t = np.asarray(record.t_s, float)
    return float(np.median(np.diff(t))) if len(t) > 1 else 1.0


def _decimate(v: np.ndarray, n: int, how: str) -> list[float]:
    """v as a list, cut to at most MAX_SERIES values by blocks: first, max, min or median."""
    a = np.asarray(v, float)[:n]
    if len(a) <= MAX_SERIES:
        return a.tolist()
    k = int(math.ceil(len(a) / MAX_SERIES))
    pad = (-len(a)) % k
    b = np.concatenate([a, np.full(pad, np.nan)]).reshape(-1, k)
    if how == "first":
        return b[:, 0].tolist()
    with warnings.catch_warnings():  # a block of NaN only (nothing measured) stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        if how == "max":
            return np.nanmax(b, axis=1).tolist()
        if how == "min":
            return np.nanmin(b, axis=1).tolist()
        return np.nanmedian(b, axis=1).tolist()


def _thin(p: np.ndarray, n: int) -> np.ndarray:
    if len(p) <= n:
        return p
    idx = np.unique(np.linspace(0, len(p) - 1, n).round().astype(int))
    return p[idx]


def _rounded(wp: np.ndarray | None) -> list[list[float]] | None:
    return None if wp is None else np.round(np.asarray(wp, float), 1).tolist()


def _mean(v: np.ndarray) -> float | None:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else None


def _hex(icao: int) -> str:
    return f"{icao:06X}"


def json_ready(x: Any, where: str = "report") -> Any:
    """JSON-ready: floats that are NaN or infinite become None; numpy scalars, arrays, tuples,
    paths and dataclasses become plain values; anything else is an error naming its key."""
    if isinstance(x, dict):
        return {str(k): json_ready(v, f"{where}.{k}") for k, v in x.items()}
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return json_ready(dataclasses.asdict(x), where)
    if isinstance(x, (list, tuple)):
        return [json_ready(v, where) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist(), where)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, Path):
        return str(x)
    raise ValueError(f"{where}: a {type(x).__name__} ({x!r}) cannot go into report.json")
