"""The shared channel's receivers in a process of their own.

Fifty UAVs are some 250 Python threads (vehicle, service loop, MAVLink reader and heartbeat,
ADS-B OUT) in the fleet's process; the fleet loop, which renders and demodulates the channel,
then waits for the GIL at every numpy or numba call (each releases it, and another thread takes
it). In a process of its own the rendering and decoding run on their own interpreter (and,
on a machine with a free core, on that core). The loop hands over each pass's bursts with
the antennas' positions and gets back the frames of the pass before: one pass late, well
within the channel's lag. When the worker cannot keep up (the machine is loaded), the loop
goes on and hands over the bursts gathered meanwhile at the next chance: the decoded
pictures fall behind, and the run says by how much (RunStats.channel_behind_s).
"""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

import numpy as np

from adsb.channel import Burst, LinkBudget, Receiver
from adsb.types import Frame

GROUND = -1  # the ground station's antenna key; onboard antennas are keyed by UAV index


@dataclass
class Request:
    """One pass: the bursts sent before until_s, where every antenna is now, and which ones
    leave (their UAV landed: decode what they still hold, report, forget)."""

    bursts: list[Burst]
    until_s: float
    antennas: dict[int, tuple[tuple[float, float, float], int | None]]
    retire: list[int] = field(default_factory=list)
    flush: bool = False  # the end of the run: decode everything held


@dataclass
class Reply:
    frames: dict[int, list[Frame]]
    tallies: dict[int, tuple[int, int]]  # key -> (bursts heard, frames decoded) so far
    samples: int = 0  # I/Q samples rendered for this pass


def _serve(conn: Connection, budget: LinkBudget, seed: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the fleet's: it ends the run
    rx: dict[int, Receiver] = {}
    while True:
        req: Request | None = conn.recv()
        if req is None:
            return
        frames: dict[int, list[Frame]] = {}
        tallies: dict[int, tuple[int, int]] = {}
        for key, (pos, own) in req.antennas.items():
            if key not in rx:
                rx[key] = Receiver(pos, np.random.default_rng([seed, 17, key + 1]), own_icao=own,
                                   budget=budget)
            else:
                rx[key].pos_m = np.asarray(pos, float)
        before = sum(r.stats.samples for r in rx.values())
        for key, r in rx.items():
            frames[key] = r.receive(req.bursts, req.until_s)
            if req.flush or key in req.retire:
                frames[key] += r.flush()
            tallies[key] = (r.stats.bursts, r.stats.frames)
        samples = sum(r.stats.samples for r in rx.values()) - before
        for key in req.retire:
            rx.pop(key, None)
        conn.send(Reply(frames, tallies, samples))


class ChannelProcess:
    """exchange() once a pass: this pass's request in, the previous pass's reply out."""

    def __init__(self, budget: LinkBudget, seed: int) -> None:
        ctx = mp.get_context("spawn")  # the fleet's process is full of threads: never fork it
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, budget, seed), daemon=True,
                                 name="fleet-channel")
        self._proc.start()
        child.close()
        self._outstanding = False
        self.samples = 0

    @property
    def pid(self) -> int | None:
        """The worker process's id (for its memory)."""
        return self._proc.pid

    def ready(self) -> bool:
        """True when the worker has answered the last request (or none is out)."""
        return not self._outstanding or self._conn.poll(0)

    def exchange(self, req: Request) -> Reply | None:
        """Send req; return the reply to the one before (None the first time). Call it when
        ready(): a channel that cannot keep up then falls behind (its frames come later, the
        pictures go stale) without stopping the fleet's loop."""
        reply = self._collect()
        self._conn.send(req)
        self._outstanding = True
        return reply

    def finish(self, req: Request) -> list[Reply]:
        """The last request (flush) and every reply still due."""
        out = [r for r in (self._collect(),) if r is not None]
        req.flush = True
        self._conn.send(req)
        self._outstanding = True
        last = self._collect()
        if last is not None:
            out.append(last)
        return out

    def _collect(self) -> Reply | None:
        if not self._outstanding:
            return None
        reply: Reply = self._conn.recv()
        self._outstanding = False
        self.samples += reply.samples
        return reply

    def close(self) -> None:
        try:
            self._conn.send(None)
        except OSError:
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.terminate()
        self._conn.close()
