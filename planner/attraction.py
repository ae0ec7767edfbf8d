"""The attraction mechanism: where on the face into the next cell the UAV should exit.

The moves inside the sliding window (up to three for a window of four cells) decide the part
of the exit face (the face between the window's first and second cells) that the exit point
may use. Every later move along an axis lying in the face's plane is a direction change
toward which the exit is pulled: the face is cut to its half on that side. Two such axes give
a quadrant, one a half, none the whole face. A change back to the face-normal axis (x, y, x)
has no in-plane direction, so that window gives a half, not a quadrant. The exit point of one
cell is the entry point of the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.airspace import Airspace, clearance_m
from planner.geometry import heading_change_rad

Move = tuple[int, int]  # (axis 0/1/2, sign +1/-1)


class NoExitError(ValueError):
    """No point on the exit face is clear of the buildings."""


@dataclass(frozen=True)
class FaceRegion:
    """An axis-aligned rectangle on a cell face: lo[axis] == hi[axis]."""

    axis: int
    lo: np.ndarray
    hi: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """The middle of the rectangle."""
        return (self.lo + self.hi) / 2.0

    @property
    def area_m2(self) -> float:
        """Area of the rectangle."""
        ext = np.delete(self.hi - self.lo, self.axis)
        return float(np.prod(ext))


def moves(airspace: Airspace, cells: list[int]) -> list[Move]:
    """The (axis, sign) of each step of a route of face-adjacent cells."""
    out: list[Move] = []
    for a, b in zip(cells, cells[1:], strict=False):
        d = np.subtract(airspace.ijk(b), airspace.ijk(a))
        if int(np.abs(d).sum()) != 1:
            raise ValueError(f"cells {a} and {b} are not face neighbours")
        axis = int(np.flatnonzero(d)[0])
        out.append((axis, int(d[axis])))
    return out


def direction_changes(window_moves: list[Move]) -> int:
    """How many times the move direction changes inside the window."""
    return sum(1 for a, b in zip(window_moves, window_moves[1:], strict=False) if a != b)


def exit_region(airspace: Airspace, window: list[int], attraction: bool = True) -> FaceRegion:
    """The part of the face from window[0] into window[1] that the exit point may use."""
    if len(window) < 2:
        raise ValueError("window: need at least two cells to have an exit face")
    ms = moves(airspace, window)
    axis, sign = ms[0]
    box = airspace.cell_box(window[0])
    lo = np.asarray(box.min_m, dtype=float).copy()
    hi = np.asarray(box.max_m, dtype=float).copy()
    face = hi[axis] if sign > 0 else lo[axis]
    lo[axis] = hi[axis] = face
    if attraction:
        pulled: set[int] = set()
        for ax2, sgn2 in ms[1:]:
            if ax2 == axis or ax2 in pulled:
                continue
            pulled.add(ax2)
            mid = (lo[ax2] + hi[ax2]) / 2.0
            if sgn2 > 0:
                lo[ax2] = mid
            else:
                hi[ax2] = mid
    return FaceRegion(axis=axis, lo=lo, hi=hi)


def exit_point(
    airspace: Airspace,
    window: list[int],
    *,
    attraction: bool = True,
    margin_m: float = 2.0,
    entry: np.ndarray | None = None,
    after: np.ndarray | None = None,
    max_pitch_deg: float | None = None,
    heading_from: np.ndarray | None = None,
    max_turn_deg: float | None = None,
    inset_m: float = 5.0,
    samples: int = 21,
    roomy_m: float = 10.0,
    rng: np.random.Generator | None = None,
    lane_right_m: float = 0.0,
    lane_up_m: float = 0.0,
) -> np.ndarray:
    """The exit point: the free point of the allowed region nearest its centre; with a lane,
    that point moved lane_right_m to the right of the direction of travel and lane_up_m up
    (`lane_offset`, `_in_lane`).

    With `rng`, a random free point instead (the paper's no-attraction baseline, with
    `attraction=False`: a random exit on the face); the other rules below still apply.

    With `entry` (and `after`, the point the next cell must reach, given for the last exit)
    and `max_pitch_deg`, the straight lines entry -> exit and exit -> after must also climb
    no steeper than 80% of the pitch limit: a cell crossed top to bottom needs its exit
    offset sideways from its entry, or no path in it can meet the pitch constraint.
    With `heading_from` (the point before `entry`) and `max_turn_deg`, points that keep the
    horizontal heading change at `entry` within the limit are preferred, where any exist.
    Within each choice, points more than `roomy_m` beyond the margin from every building come
    first: the next cell's path must be able to turn away from a wall it arrives facing.
    """
    region = exit_region(airspace, window, attraction)
    whole = exit_region(airspace, window, attraction=False)
    pitched = max_pitch_deg is not None and entry is not None
    turned = pitched and heading_from is not None and max_turn_deg is not None
    tries = [(region, True, True), (region, True, False), (whole, True, True),
             (whole, True, False), (region, False, False), (whole, False, False)]
    for reg, use_pitch, use_turn in tries:
        if (use_pitch and not pitched) or (use_turn and not turned):
            continue
        pts = _free_points_by_centre(airspace, reg, margin_m, inset_m, samples, roomy_m, rng)
        pts = pts[_rules_ok(pts, entry if use_pitch else None, after, max_pitch_deg,
                            heading_from if use_turn else None, max_turn_deg)]
        if len(pts):
            if lane_right_m == 0.0 and lane_up_m == 0.0:
                return pts[0].copy()
            return _in_lane(airspace, reg, pts, moves(airspace, window),
                            lane_right_m, lane_up_m, inset_m, margin_m, roomy_m,
                            entry if use_pitch else None, after, max_pitch_deg,
                            heading_from if use_turn else None, max_turn_deg)
    raise NoExitError(
        f"no point on the face from cell {window[0]} into cell {window[1]} is clear of buildings"
    )


def lane_offset(window_moves: list[Move], right_m: float, up_m: float) -> np.ndarray:
    """The vector from the centre lane's exit to a lane's on the window's exit face:
    right_m to the right of the direction of travel and up_m up.

    Through a wall (the first move horizontal) travel is the face normal and right is
    travel x up: flying east, south. Flows through one face in opposite directions keep to
    opposite sides, as traffic keeping right does, and lanes keep their order through turns
    (right stays right, as on a road). Through a floor or a ceiling travel is taken from the
    window's next horizontal move (east when it has none): right is right of it and "up" is
    ahead along it, so the order of the lanes is the same on the walls before and after.
    """
    axis, _ = window_moves[0]
    z = np.array([0.0, 0.0, 1.0])
    if axis != 2:
        travel = np.zeros(3)
        travel[axis] = window_moves[0][1]
        return right_m * np.cross(travel, z) + up_m * z
    forward = np.array([1.0, 0.0, 0.0])
    for ax2, sgn2 in window_moves[1:]:
        if ax2 != 2:
            forward = np.zeros(3)
            forward[ax2] = sgn2
            break
    return right_m * np.cross(forward, z) + up_m * forward


def _inset(region: FaceRegion, inset_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The region kept inset_m (at most a quarter of its width) from the face's edges, so
    a point in it lies inside the two neighbouring cells only."""
    lo, hi = region.lo.copy(), region.hi.copy()
    for a in range(3):
        if a != region.axis:
            pad = min(inset_m, 0.25 * (hi[a] - lo[a]))
            lo[a], hi[a] = lo[a] + pad, hi[a] - pad
    return lo, hi


def _rules_ok(pts: np.ndarray, entry: np.ndarray | None, after: np.ndarray | None,
              max_pitch_deg: float | None, heading_from: np.ndarray | None,
              max_turn_deg: float | None) -> np.ndarray:
    """Which exit points keep the pitch rule (entry -> exit, exit -> after) and, with
    heading_from, the turn rule at the entry."""
    ok = np.ones(len(pts), bool)
    if entry is None or max_pitch_deg is None:
        return ok
    e = np.asarray(entry, dtype=float)
    ok &= _pitch_ok(e[None], pts, max_pitch_deg)
    if after is not None:
        ok &= _pitch_ok(pts, np.asarray(after, dtype=float)[None], max_pitch_deg)
    if heading_from is not None and max_turn_deg is not None:
        ok &= _turn_ok(np.asarray(heading_from, dtype=float), e, pts, max_turn_deg)
    return ok


def _in_lane(airspace: Airspace, region: FaceRegion, allowed: np.ndarray,
             window_moves: list[Move],
             right_m: float, up_m: float, inset_m: float, margin_m: float, roomy_m: float,
             entry: np.ndarray | None, after: np.ndarray | None, max_pitch_deg: float | None,
             heading_from: np.ndarray | None, max_turn_deg: float | None) -> np.ndarray:
    """A lane's exit: the centre lane's (`allowed[0]`, the first of the points that met the
    rules) moved by the lane's offset, kept in the region's inset, where it meets the same
    rules; else the allowed point nearest that target. Moving the chosen point, rather than
    starting the search elsewhere, keeps lanes apart where a rule (pitch, turn, a building)
    draws every search to the same allowed point; where a wall cuts the lateral offset, the
    nearest allowed point keeps the vertical one."""
    chosen = allowed[0]
    lo, hi = _inset(region, inset_m)
    target = np.clip(chosen + lane_offset(window_moves, right_m, up_m), lo, hi)
    # Roomy where `chosen` was (more than roomy_m beyond the margin: _free_points_by_centre),
    # or half as roomy: a lane 11 m from a wall still leaves the next cell room to turn.
    static = list(airspace.static)
    need_m = min(float(clearance_m(chosen[None], static)[0]), margin_m + roomy_m / 2.0)
    cands = np.concatenate([target[None], allowed])
    ok = clearance_m(cands, static) >= need_m
    ok[0] &= bool(_rules_ok(target[None], entry, after, max_pitch_deg, heading_from,
                            max_turn_deg)[0])
    if ok[0]:
        return target
    rest = cands[1:][ok[1:]]
    if not len(rest):
        return chosen.copy()
    return rest[int(np.argmin(np.linalg.norm(rest - target, axis=1)))].copy()


def horizontal_turns_deg(points: np.ndarray) -> np.ndarray:
    """Change of horizontal heading at each inner vertex of a polyline (0 where undefined)."""
    d = np.diff(np.asarray(points, dtype=float), axis=0)
    return np.degrees(heading_change_rad(d[:-1], d[1:]))


def _turn_ok(
    before: np.ndarray, at: np.ndarray, pts: np.ndarray, max_turn_deg: float
) -> np.ndarray:
    return heading_change_rad(at - before, pts - at) <= np.radians(max_turn_deg)


def _pitch_ok(a: np.ndarray, b: np.ndarray, max_pitch_deg: float) -> np.ndarray:
    d = b - a
    return np.abs(d[:, 2]) <= 0.8 * np.tan(np.radians(max_pitch_deg)) * np.hypot(d[:, 0], d[:, 1])


def _free_points_by_centre(
    airspace: Airspace, region: FaceRegion, margin_m: float, inset_m: float, samples: int,
    roomy_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Grid points of the region clear of buildings, roomy ones first, then nearest the centre
    (with `rng`: in random order)."""
    lo, hi = _inset(region, inset_m)
    axes = [a for a in range(3) if a != region.axis]
    u = np.linspace(lo[axes[0]], hi[axes[0]], samples)
    v = np.linspace(lo[axes[1]], hi[axes[1]], samples)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    pts = np.empty((uu.size, 3))
    pts[:, region.axis] = lo[region.axis]
    pts[:, axes[0]] = uu.ravel()
    pts[:, axes[1]] = vv.ravel()
    centre = (lo + hi) / 2.0
    order = (np.argsort(np.linalg.norm(pts - centre, axis=1), kind="stable") if rng is None
             else rng.permutation(len(pts)))
    pts = pts[order]
    # The same Euclidean margin as the cell planner's endpoint check.
    clear = clearance_m(pts, list(airspace.static))
    roomy = clear > margin_m + roomy_m
    return np.concatenate([pts[roomy], pts[~roomy & (clear > margin_m)]])
