"""Planner parameters: defaults are the paper's Tables 1 and 2; JSON "params" overrides them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from planner.limits import PARAM_MAX


@dataclass(frozen=True)
class PlannerParams:
    """Every tunable of SSP and PSO-RRT, in SI units with the unit in the name."""

    # SSP (eq. 1): CT_n = k1*O_n + k2*AEC_n. The paper's text says k1 >> k2, its simulation
    # table uses these values; the table wins (see docs/planner.md).
    k1: float = 0.01
    k2: float = 0.99
    window_cells: int = 4
    # PSO-RRT swarm: tree paths and their smoothing.
    rrt_paths: int = 15
    birrt_paths: int = 15
    step_m: float = 10.0
    waypoints: int = 10
    goal_bias: float = 0.2
    tree_max_iterations: int = 4000
    time_budget_s: float = 5.0
    # PSO.
    iterations: int = 100
    inertia: float = 0.8
    c1: float = 1.4
    c2: float = 1.4
    speed_limit: float = 2.5
    # Cost (eq. 4).
    k3: float = 0.8
    k4: float = 0.2
    k5: float = 100.0
    k6: float = 100.0
    # Constraints C1-C7 and the safety volume.
    max_segment_m: float = 40.0
    max_length_m: float = 400.0
    max_turn_deg: float = 60.0
    max_pitch_deg: float = 45.0
    margin_m: float = 2.0
    # This UAV's lane (planner.attraction.exit_point): its exit points lie this far from the
    # centre of the face region the attraction mechanism allows, to the right of its
    # direction of travel and above. UAVs sharing a route then pass each face at their own
    # points, not all at one (0, 0: the paper's single-UAV choice, the region's centre).
    lane_right_m: float = 0.0
    lane_up_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"params.{f.name}: must be a finite number, got {v!r}")
        positive = ("step_m", "max_segment_m", "max_length_m", "speed_limit", "time_budget_s")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"params.{name}: must be > 0, got {getattr(self, name)}")
        non_negative = ("k1", "k2", "k3", "k4", "k5", "k6", "margin_m", "inertia", "c1", "c2",
                        "rrt_paths", "birrt_paths", "iterations")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ValueError(f"params.{name}: must be >= 0, got {getattr(self, name)}")
        if self.waypoints < 2:
            raise ValueError(f"params.waypoints: need at least 2 (start and goal), "
                             f"got {self.waypoints}")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError(f"params.goal_bias: must be in [0, 1], got {self.goal_bias}")
        for name in ("window_cells", "tree_max_iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"params.{name}: must be >= 1, got {getattr(self, name)}")
        for name, hi in PARAM_MAX.items():
            if getattr(self, name) > hi:
                raise ValueError(f"params.{name}: must be <= {hi:g} (the limit), "
                                 f"got {getattr(self, name):g}")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> PlannerParams:
        """Defaults overridden by the keys of d; an unknown key or bad value names the field."""
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ValueError(f"params: must be an object, got {type(d).__name__}")
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key not in known:
                shown = key if key.isprintable() and len(key) <= 40 else repr(key[:40])
                raise ValueError(f"params.{shown}: unknown parameter "
                                 f"(known: {', '.join(sorted(known))})")
            default = known[key].default
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"params.{key}: must be a number, got {value!r}")
            if isinstance(value, int) and abs(value) > 2**53:
                raise ValueError(f"params.{key}: must be a number of magnitude <= 2**53, "
                                 f"got {value!r:.40}")
            if not math.isfinite(value):
                raise ValueError(f"params.{key}: must be a finite number, got {value!r}")
            if isinstance(default, int) and not isinstance(default, bool):
                if float(value) != int(value):
                    raise ValueError(f"params.{key}: must be an integer, got {value!r}")
                value = int(value)
            else:
                value = float(value)
            kwargs[key] = value
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a plain dict (for logs and result files)."""
        return asdict(self)
