"""Test infrastructure: a UDP relay on 127.0.0.1 that drops and duplicates datagrams both ways."""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time

import numpy as np


def msgid(data: bytes) -> int | None:
    """The message id of the MAVLink packet a datagram starts with (v2 or v1), else None."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | data[8] << 8 | data[9] << 16
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class LossyRelay:
    """Client side sends to `port`; the relay forwards to 127.0.0.1:`upstream_port` and back.

    Each datagram is dropped with `drop` probability and, if kept, sent twice with `dup`
    probability, independently in each direction (seeded, so a run is reproducible); kept ones
    arrive `delay_s` later (a telemetry radio's latency). A datagram whose MAVLink message id
    from the vehicle (downstream) is in `block_down` is dropped while the set holds it (a link
that loses one exchange).
    """

    def __init__(self, upstream_port: int, *, drop: float = 0.2, dup: float = 0.05,
                 seed: int = 1, delay_s: float = 0.0):
        self.upstream = ("127.0.0.1", upstream_port)
        self.drop, self.dup, self.delay_s = drop, dup, delay_s
        self.block_down: set[int] = set()
        self._queue: list = []  # (due_s, n, sock, data, addr)
        self._n = itertools.count()
        self.rng = np.random.default_rng(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.client_addr = None
        self.counts = {"up": 0, "down": 0, "dropped": 0, "duplicated": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)

    def start(self) -> LossyRelay:
        """Start relaying."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop and close the sockets."""
        self._stop.set()
        self._thread.join(timeout=2)
        self.front.close()
        self.back.close()

    def _forward(self, sock, data, addr, direction) -> None:
        self.counts[direction] += 1
        if direction == "down" and self.block_down and msgid(data) in self.block_down:
            self.counts["dropped"] += 1
            return
        if self.rng.random() < self.drop:
            self.counts["dropped"] += 1
            return
        copies = 2 if self.rng.random() < self.dup else 1
        self.counts["duplicated"] += copies - 1
        due = time.monotonic() + self.delay_s
        for _ in range(copies):
            heapq.heappush(self._queue, (due, next(self._n), sock, data, addr))
        self._flush()

    def _flush(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, _, sock, data, addr = heapq.heappop(self._queue)
            sock.sendto(data, addr)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._flush()
            wait = 0.05 if not self._queue else max(0.0, self._queue[0][0] - time.monotonic())
            ready, _, _ = select.select([self.front, self.back], [], [], min(wait, 0.05))
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.front:
                    self.client_addr = addr
                    self._forward(self.back, data, self.upstream, "up")
                elif self.client_addr is not None:
                    self._forward(self.front, data, self.client_addr, "down")
