"""The `fleet` subcommand."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add `fleet` to `sub`."""
    p = sub.add_parser(
        "fleet", help="many simulated UAVs on one simulated 1090 MHz channel, each planning "
                      "from what it decodes",
        description="Fly the paper's fleet (Table 3 airspace, 5 start/goal sets, take-offs over "
                    "200 s, 5 m/s): each UAV a simulated vehicle flown by the bridge service "
                    "over MAVLink, its ADS-B OUT on one shared channel rendered as I/Q and "
                    "decoded by our demodulator; writes report.json to --out.")
    p.add_argument("--uavs", type=int, default=50, help="number of UAVs (default: 50)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default: 1)")
    p.add_argument("--out", type=Path, default=Path("fleet-out"),
                   help="output folder (default: ./fleet-out)")
    p.add_argument("--receivers", default="ground", choices=("ground", "onboard", "both"),
                   help="who decodes the channel: the ground station (default), every UAV, "
                        "or both")
    p.add_argument("--duration-s", type=float, default=None,
                   help="sim seconds to fly (default: until every UAV has landed)")
    p.add_argument("--window", default="both", choices=("on", "off", "both"),
                   help="SSP's sliding window: on, off (the take-off route), or both runs "
                        "one after the other (default)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="sim time per wall second (default: 1, real time)")
    p.add_argument("--launch-window-s", type=float, default=200.0,
                   help="take-offs spread over this many sim seconds (default: 200)")
    p.add_argument("--avoidance", default="on", choices=("on", "off"),
                   help="each vehicle's ADS-B avoidance (ArduPilot AVD_*) from the traffic its "
                        "service forwards; with a ground receiver the ground station relays "
                        "what it decoded to every UAV (default: on)")
    p.set_defaults(func=_fleet)


MAX_UAVS = 1000
MAX_SPEEDUP = 50.0


def fleet_problem(args: argparse.Namespace) -> str | None:
    """The first option out of its range (NaN included), or None."""
    if not 1 <= args.uavs <= MAX_UAVS:
        return f"--uavs: must be 1..{MAX_UAVS}, got {args.uavs}"
    if args.seed < 0:
        return f"--seed: must be >= 0, got {args.seed}"
    d = args.duration_s
    if d is not None and not (math.isfinite(d) and 0 < d <= 86_400):
        return f"--duration-s: must be > 0 and <= 86400, got {d}"
    if not (math.isfinite(args.speedup) and 0 < args.speedup <= MAX_SPEEDUP):
        return f"--speedup: must be > 0 and <= {MAX_SPEEDUP:g}, got {args.speedup}"
    lw = args.launch_window_s
    if not (math.isfinite(lw) and 0 <= lw <= 3600):
        return f"--launch-window-s: must be 0..3600, got {lw}"
    from rpi.commands import out_dir_problem

    return out_dir_problem(Path(args.out))


def _fleet(args: argparse.Namespace) -> int:
    problem = fleet_problem(args)
    if problem is not None:
        print(f"adsb-bridge fleet: {problem}", file=sys.stderr)
        return 2
    from rpi.fleet.run import FleetOptions, run_fleet

    opts = FleetOptions(uavs=args.uavs, seed=args.seed, out_dir=args.out,
                        receivers=args.receivers, duration_s=args.duration_s,
                        window=args.window, speedup=args.speedup,
                        launch_window_s=args.launch_window_s,
                        avoidance=args.avoidance == "on")
    run_fleet(opts)
    return 0
