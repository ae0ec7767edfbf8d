"""The `run` (the bridge service) and `demo` (the README's main job) subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add `run` and `demo` to `sub`."""
    p = sub.add_parser(
        "run", help="the bridge service: ADS-B IN -> planner -> MAVLink, and ADS-B OUT",
        description="Run the bridge service from a TOML configuration "
                    "(see rpi/bridge.example.toml and docs/rpi.md).")
    p.add_argument("--config", required=True, type=Path, help="the TOML configuration file")
    p.add_argument("--check", action="store_true",
                   help="validate the configuration and the obstacles file, then exit")
    p.set_defaults(func=_run)

    d = sub.add_parser(
        "demo", help="the end-to-end demo: synthetic traffic, planning, a simulated flight",
        description="Synthesise an I/Q capture of traffic, decode it, plan through the Table 3 "
                    "airspace, fly the route on a simulated vehicle over loopback, re-plan "
                    "around a broadcast obstacle, and write a summary, a PNG and a JSON report.")
    d.add_argument("--out", type=Path, default=Path("demo-out"),
                   help="output folder (default: ./demo-out)")
    d.add_argument("--seed", type=int, default=7, help="random seed (default: 7)")
    d.add_argument("--speedup", type=float, default=20.0,
                   help="simulated-vehicle time acceleration (default: 20)")
    d.add_argument("--capture-s", type=float, default=8.0,
                   help="seconds of synthetic I/Q at 2.4 Msps (default: 8)")
    d.add_argument("--no-plot", action="store_true", help="skip the PNG")
    d.add_argument("--http-port", type=int, default=8080,
                   help="the live map's port (default: 8080, or a free one if that is held; "
                        "0: no live map)")
    d.add_argument("--http-bind", default="127.0.0.1",
                   help="the live map's address (default: 127.0.0.1; 0.0.0.0 to open it "
                        "from another machine)")
    d.add_argument("--serve", action="store_true",
                   help="keep the live map up after the run, until Ctrl-C")
    d.set_defaults(func=_demo)


def _run(args: argparse.Namespace) -> int:
    from rpi.config import ConfigError, load_config

    try:
        cfg = load_config(args.config)
    except ConfigError as e:
        print(f"adsb-bridge run: {e}", file=sys.stderr)
        return 2
    from rpi.service import ServiceError, run_service

    try:
        return run_service(cfg, check_only=args.check)
    except ConfigError as e:
        print(f"adsb-bridge run: {e}", file=sys.stderr)
        return 2
    except ServiceError as e:
        print(f"adsb-bridge run: {e}", file=sys.stderr)
        return 1


def _demo(args: argparse.Namespace) -> int:
    from rpi.demo import DemoOptions, run_demo

    problem = _demo_problem(args)
    if problem is not None:
        print(f"adsb-bridge demo: {problem}", file=sys.stderr)
        return 2
    if not 0 <= args.http_port <= 65535:
        print(f"adsb-bridge demo: --http-port: must be 0-65535, got {args.http_port}",
              file=sys.stderr)
        return 2
    if args.serve and args.http_port == 0:
        print("adsb-bridge demo: --serve needs the live map (--http-port is 0)", file=sys.stderr)
        return 2
    opts = DemoOptions(out_dir=args.out, seed=args.seed, speedup=args.speedup,
                       capture_s=args.capture_s, plot=not args.no_plot,
                       http_port=args.http_port or None, http_bind=args.http_bind,
                       serve=args.serve)
    return run_demo(opts)


def _demo_problem(args: argparse.Namespace) -> str | None:
    """The first demo option out of its range (NaN included), or None."""
    from mavlink_bridge.limits import MAX_SPEEDUP
    from rpi.limits import MAX_CAPTURE_S

    if args.seed < 0:
        return f"--seed: must be >= 0, got {args.seed}"
    if not 0 < args.speedup <= MAX_SPEEDUP:
        return f"--speedup: must be > 0 and <= {MAX_SPEEDUP:g}, got {args.speedup}"
    if not 0 < args.capture_s <= MAX_CAPTURE_S:
        return f"--capture-s: must be > 0 and <= {MAX_CAPTURE_S:g} s, got {args.capture_s}"
    return out_dir_problem(Path(args.out))


def out_dir_problem(out: Path) -> str | None:
    """Why --out cannot be the output folder (not a folder, no permission), or None."""
    import os

    if out.exists() and not out.is_dir():
        return f"--out: {out} is not a folder"
    parent = out if out.exists() else out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent  # the missing folders are created
    if not parent.is_dir():
        return f"--out: {parent} is not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"--out: no permission to write in {parent}"
    return None
