"""The rpi figures: the demo's top and side views (buildings, traffic, the planned route and the
track), the fleet's channel-capacity sweep, and the figures of an `adsb-bridge fleet` run."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from planner.geometry import Box

if TYPE_CHECKING:
    from planner.airspace import Airspace
    from rpi.fleet.record import FleetRecord

# One colour and marker per receiver mode, in every fleet figure.
MODE_STYLE = {"ground": ("#1f77b4", "o", "ground station"),
              "onboard": ("#d62728", "s", "onboard")}


def _rect(ax, box: Box, dims: tuple[int, int], **kw) -> None:
    from matplotlib.patches import Rectangle

    i, j = dims
    ax.add_patch(Rectangle((box.min_m[i], box.min_m[j]), box.size_m[i], box.size_m[j], **kw))


def plot_demo(path: str | Path, *, bounds: Box, buildings: list[Box],
              traffic_boxes: dict[str, Box], broadcast_boxes: dict[str, Box],
              traffic_points: dict[str, np.ndarray], planned: np.ndarray,
              final: np.ndarray, track: np.ndarray, cells: tuple[int, int, int],
              title: str) -> Path:
    """Write a PNG with a top view (x-y) and two side views (x-z, y-z)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(15, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.15, 1])
    top = fig.add_subplot(grid[:, 0])
    side_x = fig.add_subplot(grid[0, 1])
    side_y = fig.add_subplot(grid[1, 1])
    hmax = max((b.max_m[2] for b in buildings), default=1.0)
    cmap = plt.get_cmap("Greys")
    views = ((top, (0, 1), "x east (m)", "y north (m)"),
             (side_x, (0, 2), "x east (m)", "z up (m)"),
             (side_y, (1, 2), "y north (m)", "z up (m)"))
    for ax, dims, xl, yl in views:
        i, j = dims
        order = sorted(buildings, key=lambda b: b.max_m[2])
        for b in order:
            shade = 0.25 + 0.55 * b.max_m[2] / hmax
            _rect(ax, b, dims, facecolor=cmap(shade), edgecolor="0.3", linewidth=0.4,
                  alpha=0.8 if ax is top else 0.35)
        for k, b in traffic_boxes.items():
            _rect(ax, b, dims, facecolor="orange", edgecolor="darkorange", alpha=0.35,
                  linewidth=1.0, label="traffic safety box" if k == next(iter(traffic_boxes))
                  else None)
        for k, b in broadcast_boxes.items():
            _rect(ax, b, dims, facecolor="red", edgecolor="darkred", alpha=0.5, linewidth=1.2,
                  label="broadcast obstacle" if k == next(iter(broadcast_boxes)) else None)
        if len(planned):
            ax.plot(planned[:, i], planned[:, j], "--", color="tab:blue", lw=1.4,
                    label="planned route")
        if len(final) and not np.array_equal(final, planned):
            ax.plot(final[:, i], final[:, j], "-", color="tab:green", lw=1.6,
                    label="route after re-plan")
        if len(track):
            ax.plot(track[:, i], track[:, j], "-", color="black", lw=1.0, label="flown track")
        for name, p in traffic_points.items():
            ax.plot(p[i], p[j], "^", color="darkorange", ms=8)
            ax.annotate(name, (p[i], p[j]), xytext=(4, 4), textcoords="offset points",
                        fontsize=8, color="darkorange")
        if len(planned):
            ax.plot(*planned[0, [i, j]], "o", color="tab:blue", ms=7)
            ax.plot(*planned[-1, [i, j]], "*", color="tab:red", ms=13)
        lo, hi = bounds.min_m, bounds.max_m
        ax.set_xlim(lo[i], hi[i])
        ax.set_ylim(lo[j], hi[j])
        # The cell grid SSP plans over.
        for a, n, setter in ((i, cells[i], ax.axvline), (j, cells[j], ax.axhline)):
            for c in range(1, n):
                setter(lo[a] + c * (hi[a] - lo[a]) / n, color="0.85", lw=0.6, zorder=0)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
    top.set_aspect("equal")
    top.set_title("top view")
    side_x.set_title("side view from the south")
    side_y.set_title("side view from the east")
    handles, labels = top.get_legend_handles_labels()
    top.legend(handles, labels, loc="upper left", fontsize=8, framealpha=0.9)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_fleet_capacity(path: str | Path, results: dict[int, dict[str, dict[str, float]]],
                        duration_s: float) -> Path:
    """The channel-capacity sweep: decoded share and traffic-picture staleness against the
    number of UAVs on one 1090 MHz channel, for the ground and onboard receivers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted(results)
    need = ("decoded_share", "age_median_s", "age_p95_s")
    for n in sizes:
        for mode in MODE_STYLE:
            missing = [k for k in need if k not in results[n].get(mode, {})]
            if missing:
                raise ValueError(f"results[{n}][{mode!r}]: missing {', '.join(missing)}")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for mode, (colour, marker, label) in MODE_STYLE.items():
        label = f"{label} (sampled UAVs)" if mode == "onboard" else label
        share = [100 * results[n][mode]["decoded_share"] for n in sizes]
        ax1.plot(sizes, share, marker=marker, color=colour, label=label)
        dy = 8 if mode == "onboard" else -13
        for n, s in zip(sizes, share, strict=True):
            ax1.annotate(f"{s:.1f}", (n, s), textcoords="offset points", xytext=(0, dy),
                         ha="center", fontsize=8, color=colour)
        med = [results[n][mode]["age_median_s"] for n in sizes]
        p95 = [results[n][mode]["age_p95_s"] for n in sizes]
        ax2.plot(sizes, med, marker=marker, color=colour, label=f"{label}: median")
        ax2.plot(sizes, p95, marker=marker, color=colour, ls="--", label=f"{label}: 95th pct")
    occ = [100 * results[n]["ground"]["occupancy"] for n in sizes]
    # Pure ALOHA with no capture: a burst survives only if no other starts within one burst
    # time either side of it, exp(-2G) with G the channel's busy share.
    aloha = [100 * np.exp(-2 * o / 100) for o in occ]
    ax1.plot(sizes, aloha, color="grey", ls=":", label="pure ALOHA, no capture: exp(-2G)")
    ax1.set_xscale("log")
    ax1.set_xlabel("UAVs sharing the channel (and the share of time it is busy)")
    ax1.set_ylabel("squitters decoded (%)")
    ax1.set_ylim(0, 105)
    ax1.set_xticks(sizes, [f"{n}\n{o:.0f} %" for n, o in zip(sizes, occ, strict=True)],
                   fontsize=8)
    ax1.minorticks_off()
    ax1.set_title("Share of the others' squitters decoded")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="lower left", fontsize=8)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xticks(sizes, [str(n) for n in sizes])
    ax2.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax2.set_xlabel("UAVs sharing the channel")
    ax2.set_ylabel("age of the newest position (s)")
    ax2.axhline(duration_s, color="grey", lw=0.8, ls=":")
    ax2.text(sizes[0], duration_s * 0.8, "never located", fontsize=8, color="grey")
    ax2.set_title("Staleness of the traffic picture")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(loc="upper left", fontsize=8, bbox_to_anchor=(1.02, 1.0), handlelength=3.5)
    fig.suptitle("1090 MHz capacity: UAVs at 1 W, DO-260B rates, Table 3 airspace, 2.4 Msps cu8")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# --- `adsb-bridge fleet`: the figures of one invocation's runs -------------------------------

FLEET_FIGURES = ("fleet_occupancy.png", "fleet_cells.png", "fleet_picture.png",
                 "fleet_separation.png")
WINDOW_LABEL = {True: "SSP + sliding window", False: "fixed route"}  # planner.plots' colours
MODE_LINE = {"ground": "--", "onboard": ":"}


def plot_fleet(out_dir: str | Path, records: list[FleetRecord],
               airspace: Airspace | None = None) -> list[Path]:
    """Every figure of a fleet run into out_dir: max UAVs per cell over time (Fig. 12) and per
    cell (Fig. 13), decoded share and picture error, separation, and one top view of the
    tracks per run (fleet_tracks_<run>.png; over the airspace's cells and buildings if
    given)."""
    from rpi.fleet.report import run_name

    if not records:
        raise ValueError("records: no fleet run to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [_fleet_occupancy(out / FLEET_FIGURES[0], records),
             _fleet_cells(out / FLEET_FIGURES[1], records),
             _fleet_picture(out / FLEET_FIGURES[2], records),
             _fleet_separation(out / FLEET_FIGURES[3], records)]
    for r in records:
        name = run_name(r).replace(".", "_").replace("+", "_")
        paths.append(_fleet_tracks(out / f"fleet_tracks_{name}.png", r, airspace))
    return paths


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fleet_save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def _label(ax, xlabel: str, ylabel: str, title: str, *, axis: str = "both",
           which: str = "major") -> None:
    """Labels, title, a light grid and the legend outside the axes (right of them)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, axis=axis, which=which)
    _outside_legend(ax)


def _outside_legend(ax, **kw) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0,
                  **kw)


def _fleet_occupancy(path: Path, records: list[FleetRecord]) -> Path:
    """Figs. 12-13 of the fleet: one row per run (window on / off), the most UAVs in any one
    cell at each second from the truth (black) and from the counts the UAVs planned with
    (dashed, one colour per receiver mode); beside them each run's peaks (Fig. 12's bars)."""
    from rpi.fleet.report import occupancy

    plt = _pyplot()
    n = len(records)
    fig = plt.figure(figsize=(14, 1.2 + 2.6 * n))
    grid = fig.add_gridspec(n, 2, width_ratios=[2.4, 1])
    bars = fig.add_subplot(grid[:, 1])
    rows: list = []
    width = 0.8 / (1 + max(len(r.modes) for r in records))
    for k, r in enumerate(records):
        ax = fig.add_subplot(grid[k, 0], sharex=rows[0] if rows else None)
        rows.append(ax)
        occ = occupancy(r)
        t = np.asarray(occ["t_s"], float)
        series = [("truth", "k", "-", occ["true"])] + [
            (f"decoded, {MODE_STYLE.get(m, ('', '', m))[2]}", _mode_colour(m),
             MODE_LINE.get(m, "-."), occ["decoded"][m]) for m in r.modes]
        for i, (what, colour, ls, summ) in enumerate(series):
            v = np.asarray(summ["series"], float)
            if len(v):
                ax.step(t[:len(v)], v, where="post", ls=ls, lw=1.5 if i == 0 else 1.1,
                        color=colour, label=f"{what} (peak {_num(summ['peak'], '.0f')}, "
                                            f"busy mean {_num(summ['mean_busy'], '.2f')})")
            peak = summ["peak"] if summ["peak"] is not None else 0.0
            x = k + (i - (len(series) - 1) / 2) * width
            bars.bar(x, peak, width=width * 0.95, color=colour, alpha=0.8,
                     label=what if not any(what == h for h in
                                           bars.get_legend_handles_labels()[1]) else None)
            bars.annotate(f"{peak:.0f}", (x, peak), textcoords="offset points", xytext=(0, 2),
                          ha="center", fontsize=8)
        ax.set_ylabel("most UAVs\nin one cell")
        ax.set_title(f"{WINDOW_LABEL[r.window]}, receivers: {'+'.join(r.modes)}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
        _outside_legend(ax)
    rows[-1].set_xlabel("sim time (s)")
    bars.set_xticks(range(n), [f"{WINDOW_LABEL[r.window]}\n{'+'.join(r.modes)}"
                               for r in records], fontsize=8)
    top = max([0.0] + [float(v) for r in records for v in r.true_max]
              + [float(v) for r in records for m in r.modes for v in r.decoded_max[m]])
    bars.set_ylim(0, top * 1.2 + 1)
    bars.set_ylabel("peak: most UAVs in one cell")
    bars.set_title("Fig. 12: peak per run")
    bars.grid(alpha=0.3, axis="y")
    bars.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8)
    fig.suptitle(f"{len(records[0].uavs)} UAVs: cell occupancy with and without the sliding "
                 "window, from what was decoded beside the truth")
    return _fleet_save(fig, path)


def _fleet_cells(path: Path, records: list[FleetRecord]) -> Path:
    """Fig. 13 of the fleet: the most UAVs seen at once in each cell some UAV entered, per run
    (bars: the truth; black marks: each mode's decoded counts), and how those maxima spread
    over the cells used."""
    from matplotlib.ticker import MaxNLocator

    from planner.plots import colour_of

    plt = _pyplot()
    fig, (cells, hist) = plt.subplots(2, 1, figsize=(13, 7.5))
    true = np.array([r.true_max_per_cell for r in records], float)
    used = np.flatnonzero(true.max(axis=0) > 0) if true.size else np.array([], int)
    pos = np.arange(len(used))
    width = 0.8 / len(records)
    top = int(true.max()) if true.size else 0
    for k, r in enumerate(records):
        label = f"{WINDOW_LABEL[r.window]} ({'+'.join(r.modes)})"
        colour = colour_of(WINDOW_LABEL[r.window])
        x = pos + (k - (len(records) - 1) / 2) * width
        cells.bar(x, true[k, used], width=width * 0.95, color=colour, alpha=0.75,
                  label=f"{label}: truth")
        for m in r.modes:
            dec = np.asarray(r.decoded_max_per_cell[m], float)
            cells.plot(x, dec[used], "_" if m == "ground" else "x", ms=7, mew=1.5, color="k",
                       label=f"{label}: decoded, {MODE_STYLE.get(m, ('', '', m))[2]}")
            top = max(top, int(dec.max()) if dec.size else 0)
    cells.set_xticks(pos, [str(n + 1) for n in used], fontsize=6, rotation=90)
    cells.yaxis.set_major_locator(MaxNLocator(integer=True))
    _label(cells, "cell number (cells some UAV entered)", "most UAVs at once",
           "Fig. 13: occupancy of the cells used", axis="y")
    counts = np.arange(1, top + 1)
    n_src = sum(1 + len(r.modes) for r in records)
    width = 0.8 / max(1, n_src)
    i = 0
    for r in records:
        colour = colour_of(WINDOW_LABEL[r.window])
        sources = [("truth", np.asarray(r.true_max_per_cell, float), "")] + [
            (f"decoded, {MODE_STYLE.get(m, ('', '', m))[2]}",
             np.asarray(r.decoded_max_per_cell[m], float), "//" if m == "ground" else "..")
            for m in r.modes]
        for what, mx, hatch in sources:
            h = [np.count_nonzero(mx == c) for c in counts]
            hist.bar(counts + (i - (n_src - 1) / 2) * width, h, width=width,
                     color=colour, alpha=0.75, hatch=hatch, edgecolor="white",
                     label=f"{WINDOW_LABEL[r.window]}, {what} "
                           f"({np.count_nonzero(mx)} cells)")
            i += 1
    hist.set_xticks(counts)
    _label(hist, "most UAVs at once in a cell", "cells", "How the cells' maxima spread",
           axis="y")
    return _fleet_save(fig, path)


def _mode_colour(mode: str) -> str:
    return MODE_STYLE[mode][0] if mode in MODE_STYLE else "k"


def _fleet_picture(path: Path, records: list[FleetRecord]) -> Path:
    """The share of squitters decoded and the traffic picture's position error over time, per
    receiver mode (colour) and run (solid: window on, dashed: off)."""
    from rpi.fleet.report import TARGET_GROUND_DECODED_SHARE, share_over_time

    plt = _pyplot()
    fig, (sh, er) = plt.subplots(1, 2, figsize=(14, 4.6))
    for r in records:
        ls = "-" if r.window else "--"
        win = "window on" if r.window else "window off"
        for m in r.modes:
            colour, _, mlabel = MODE_STYLE.get(m, ("k", "o", m))
            total = r.squitters[m].decoded_share
            over = share_over_time(r.squitter_t.get(m, []))
            lab = f"{mlabel}, {win}: {_num(100 * total, '.1f')} % of {r.squitters[m].heard}"
            if over["t_s"]:
                sh.plot(over["t_s"], 100 * np.asarray(over["share"], float), ls=ls, lw=1.0,
                        color=colour, label=lab)
            elif np.isfinite(total):  # only the run's total was tallied
                sh.axhline(100 * total, ls=ls, lw=1.2, color=colour, label=f"{lab} (run total)")
            t = np.asarray(r.t_s, float)
            med = np.asarray(r.picture_error_m[m], float)
            p95 = np.asarray(r.picture_error_p95_m[m], float)
            pool = r.picture_error_pool[m]
            if len(t) and np.isfinite(med).any():
                er.plot(t, med, ls=ls, lw=1.0, color=colour,
                        label=f"{mlabel}, {win}: median {_num(pool.quantile(0.5), '.1f')} m")
                er.plot(t, p95, ls=ls, lw=0.6, color=colour, alpha=0.45,
                        label=f"{mlabel}, {win}: 95th pct {_num(pool.quantile(0.95), '.1f')} m")
    spans = [(r.t_s[0], r.t_s[-1]) for r in records if len(r.t_s) > 1]
    if spans:  # a run's total alone is a level line: over the runs' time, not 0..1
        sh.set_xlim(min(a for a, _ in spans), max(b for _, b in spans))
    sh.axhline(100 * TARGET_GROUND_DECODED_SHARE, color="grey", ls=":", lw=0.8,
               label=f"target, ground: {TARGET_GROUND_DECODED_SHARE:.0%}")
    lows = [v for line in sh.get_lines() for v in np.asarray(line.get_ydata(), float)
            if np.isfinite(v)]
    sh.set_ylim(max(0.0, min(lows, default=0.0) - 5.0), 101)
    _label(sh, "sim time (s)", "squitters decoded in each second (%)",
           "Share of the squitters heard that were decoded")
    er.set_yscale("log")
    _label(er, "sim time (s)", "horizontal error against the truth (m)",
           "Traffic picture's position error (faint: 95th percentile)", which="both")
    fig.suptitle(f"{len(records[0].uavs)} UAVs on one 1090 MHz channel: what the receivers saw")
    return _fleet_save(fig, path)


def _fleet_separation(path: Path, records: list[FleetRecord]) -> Path:
    """The closest pair of flying UAVs at each second of each run, with the planner's margin
    and every sample closer than it."""
    from planner.plots import colour_of

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 4.6))
    for r in records:
        label = WINDOW_LABEL[r.window] + ", " + "+".join(r.modes)
        colour = colour_of(WINDOW_LABEL[r.window])
        d = np.asarray(r.separation_t_m, float)
        t = np.asarray(r.t_s, float)[:len(d)]
        at = r.min_separation_at
        if len(d):
            ax.plot(t, d, lw=1.0, color=colour, ls="-" if r.window else "--",
                    label=f"{label}: min {_num(r.min_separation_m if at else None, '.1f')} m"
                          + (f" at {at[0]:.0f} s (UAVs {at[1]}, {at[2]})" if at else ""))
        if r.conflicts:
            ax.plot([c.t_s for c in r.conflicts], [c.distance_m for c in r.conflicts], "x",
                    color="tab:red", ms=5, label=f"{label}: {len(r.conflicts)} samples "
                                                 "under the margin")
    margin = records[0].margin_m
    ax.axhline(margin, color="k", ls=":", lw=1.0, label=f"planner's margin {margin:g} m")
    ax.set_yscale("log")
    _label(ax, "sim time (s)", "closest pair of flying UAVs (m)",
           "Minimum pairwise separation (true positions)", which="both")
    return _fleet_save(fig, path)


def _fleet_tracks(path: Path, record: FleetRecord, airspace: Airspace | None) -> Path:
    """Top view of one run: each UAV's first plan (dashed), its last re-plan (dotted) and its
    flight (solid), coloured by start/goal set, over the cells and buildings."""
    from rpi.fleet.report import run_name, start_goal_sets

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 8.5))
    if airspace is not None:
        hmax = max((b.max_m[2] for b in airspace.static), default=1.0)
        cmap = plt.get_cmap("Greys")
        for b in sorted(airspace.static, key=lambda b: b.max_m[2]):
            _rect(ax, b, (0, 1), facecolor=cmap(0.2 + 0.4 * b.max_m[2] / hmax),
                  edgecolor="0.5", linewidth=0.3, alpha=0.6, zorder=0)
        lo, hi = airspace.bounds.min_m, airspace.bounds.max_m
        for a, setter in ((0, ax.axvline), (1, ax.axhline)):
            for c in range(airspace.cells[a] + 1):
                setter(lo[a] + c * (hi[a] - lo[a]) / airspace.cells[a], color="0.8", lw=0.6,
                       zorder=0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    sets = start_goal_sets(record)
    palette = plt.get_cmap("tab10")
    for k in sorted(set(sets)):
        members = [u for u, s in zip(record.uavs, sets, strict=True) if s == k]
        colour = palette(k % 10)
        for n, u in enumerate(members):
            first = n == 0
            if u.planned_m is not None and len(u.planned_m):
                ax.plot(u.planned_m[:, 0], u.planned_m[:, 1], "--", lw=0.7, color=colour,
                        alpha=0.6, label="first plan" if first and k == 0 else None)
            if u.replans:
                wp = u.replans[-1][1]
                ax.plot(wp[:, 0], wp[:, 1], ":", lw=0.9, color=colour, alpha=0.8,
                        label="last re-plan" if first and k == 0 else None)
            if u.flown_m:
                f = np.asarray(u.flown_m, float)
                ax.plot(f[:, 0], f[:, 1], "-", lw=0.6, color=colour, alpha=0.7)
        s, g = members[0].start_m, members[0].goal_m
        replans = sum(len(u.replans) for u in members)
        ax.plot(*s[:2], "s", color=colour, ms=8, mec="k",
                label=f"set {k}: {len(members)} UAVs, {replans} re-plans")
        ax.plot(*g[:2], "*", color=colour, ms=14, mec="k")
    ax.plot([], [], "-", color="0.3", lw=0.8, label="flown")
    ax.plot([], [], "s", color="0.6", mec="k", label="start")
    ax.plot([], [], "*", color="0.6", mec="k", ms=12, label="goal")
    ax.set_aspect("equal")
    under = "" if airspace is None else "\n(grey: buildings, darker taller; the cell grid)"
    _label(ax, "x east (m)", "y north (m)",
           f"{run_name(record)}: {len(record.uavs)} UAVs, planned, re-planned and flown" + under)
    return _fleet_save(fig, path)


def _num(v: float | None, fmt: str) -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(v, fmt)
