"""What `adsb-bridge run` would fail on at start, found without starting: `run --check`.

The configuration's own checks (rpi.config) cover every value and range; this adds what needs
the machine: the output files' folders exist and are writable, and the planner's collision
arrays for the buildings stay within their limit. The sockets are probed by rpi.ports.
"""

from __future__ import annotations

from pathlib import Path

from adsb.encode.iqfile import output_problem
from planner.params import PlannerParams
from planner.scenario import ScenarioError, check_obstacle_load
from rpi.config import BridgeConfig


def path_problems(cfg: BridgeConfig) -> list[str]:
    """Output files whose folder is missing or not writable, or that name a directory."""
    problems = []
    paths: list[tuple[str, Path | None]] = [("outputs.json_file", cfg.outputs.json_file)]
    if cfg.ownship.sink in ("iq-file", "avr-file"):
        paths.append(("ownship.path", cfg.ownship.path))
    for field, path in paths:
        if path is not None and (why := output_problem(path)) is not None:
            problems.append(f"{field}: {why}")
    return problems


def planner_problem(cfg: BridgeConfig, buildings: int) -> str | None:
    """The planner's limit on buildings x swarm segments, or None."""
    try:
        check_obstacle_load(buildings, PlannerParams.from_dict(cfg.planner))
    except ScenarioError as e:
        return str(e).replace("params.", "planner.")  # the [planner] table of the config
    return None
