"""The `adsb-bridge` command: each package registers its own subcommands."""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import NoReturn

from rpi import jit_cache

# Before anything imports numba (it reads NUMBA_CACHE_DIR once): compiled kernels go to a
# writable folder that outlives the process, not beside the (read-only) sources.
jit_cache.configure()


class OneLineParser(argparse.ArgumentParser):
    """argparse with bad arguments reported on one line (exit 2), naming the option.

    argparse would print the whole usage first; bad input gets one line, as every other
    error of ours. Subcommand parsers are made of this class too (argparse's default).
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so it unwinds as on Ctrl-C."""


def _terminate(signum: int, frame: FrameType | None) -> NoReturn:
    """SIGTERM unwinds like Ctrl-C, so `with` blocks remove their temp files on the way out."""
    raise Terminated


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every package's subcommands."""
    # Imported here so that each package owns its subcommands; cli modules import heavy
    # dependencies only inside their handlers, to keep `--help` fast.
    from adsb.decode import cli as decode_cli
    from adsb.encode import cli as encode_cli
    from mavlink_bridge import cli as mavlink_cli
    from planner import cli as planner_cli
    from rpi import commands as rpi_commands
    from rpi import warmup
    from rpi.fleet import cli as fleet_cli

    parser = OneLineParser(
        prog="adsb-bridge",
        description="ADS-B IN/OUT, SSP + PSO-RRT planning and a MAVLink bridge for UAVs.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (encode_cli, decode_cli, planner_cli, mavlink_cli, rpi_commands, fleet_cli,
                   warmup):
        module.register(sub)
    return parser


# A value that starts with a minus and a digit and holds a comma: "-35.36,149.16,584".
_NEGATIVE_LIST = re.compile(r"^-\.?\d[\d.eE+-]*(,[^,]*)+$")


def join_negative_values(argv: Sequence[str]) -> list[str]:
    """`--origin -35.36,149.16` -> `--origin=-35.36,149.16`.

    argparse takes a word that starts with '-' for an option unless it is one plain negative
    number, so every southern or western coordinate list after an option was refused; joined
    with '=' it is read as that option's value.
    """
    out: list[str] = []
    for word in argv:
        prev = out[-1] if out else ""
        if (_NEGATIVE_LIST.match(word) and prev.startswith("--") and "=" not in prev
                and len(prev) > 2):
            out[-1] = f"{prev}={word}"
        else:
            out.append(word)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else argv))
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    # Commands with their own shutdown (run, sim-vehicle) install their handler over this one.
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except Terminated:
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # A reader such as `head` closed stdout: not an error of ours.
        sys.stderr.close()
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
