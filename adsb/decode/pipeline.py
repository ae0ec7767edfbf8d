"""Streaming I/Q to frames: chunks in any size, frames across chunk boundaries kept.

`Decoder` holds the stream state (carried bytes, the unscanned tail of magnitude samples,
the recent-ICAO filter, statistics); `decode_iq` is the one-call face for iterables of
byte chunks, used by the CLI, the Pi service and the demo.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from adsb.crc import CRC_TABLE
from adsb.decode import demod, repair
from adsb.decode.iq import magnitude
from adsb.iq_formats import bytes_per_sample
from adsb.limits import MAX_RATE_HZ, MIN_RATE_HZ
from adsb.types import Frame

BEAST_CLOCK_HZ = 12_000_000.0


def check_rate(rate_hz: float | None) -> float:
    """Return rate_hz as float, or raise ValueError naming the field."""
    if rate_hz is None:
        raise ValueError("rate_hz: the sample rate must be given (e.g. 2000000 or 2400000)")
    r = float(rate_hz)
    if not (MIN_RATE_HZ <= r <= MAX_RATE_HZ) or math.isnan(r):
        raise ValueError(
            f"rate_hz: {rate_hz} is out of range; Mode S needs {MIN_RATE_HZ:.0f} to "
            f"{MAX_RATE_HZ:.0f} samples/s"
        )
    return r


@dataclass
class DecodeStats:
    """Counters of one stream; `rejected` counts preambles that gave no frame."""

    samples: int = 0
    preambles: int = 0
    accepted: int = 0
    repaired: int = 0
    candidates: int = 0  # stage-1 hits (before the sub-sample preamble test)
    synced: int = 0  # accepted frames found by their header (no usable preamble)
    dropped_bytes: int = 0  # trailing bytes that did not make a whole sample
    dropped_buffers: int = 0  # live source: buffers lost because the decoder was behind
    late_buffers: int = 0  # live source: buffers taken from its queue over LATE_S late
    cpu_s: float = 0.0  # CPU time of the decoding threads, all workers summed
    wall_s: float = 0.0  # wall-clock time spent decoding (parallel decoding only)
    workers: int = 1
    by_df: dict[int, int] = field(default_factory=dict)

    @property
    def rejected(self) -> int:
        """Preambles that passed detection but gave no valid frame."""
        return self.preambles - self.accepted

    @property
    def msps(self) -> float:
        """Demodulation speed in millions of samples per CPU-second of this thread."""
        return self.samples / self.cpu_s / 1e6 if self.cpu_s > 0 else 0.0

    @property
    def wall_msps(self) -> float:
        """Millions of samples per wall-clock second of decoding (all workers together)."""
        return self.samples / self.wall_s / 1e6 if self.wall_s > 0 else 0.0

    def summary(self) -> str:
        """One human line for stderr."""
        speed = f"{self.msps:.1f} Msps per CPU-s"
        if self.wall_s > 0:
            speed += f", {self.wall_msps:.1f} Msps wall on {self.workers} worker(s)"
        return (
            f"samples {self.samples}, preambles {self.preambles}, accepted {self.accepted}, "
            f"repaired {self.repaired}, rejected {self.rejected}, {speed}"
            + (f", dropped {self.dropped_bytes} trailing bytes" if self.dropped_bytes else "")
            + (f", buffers dropped {self.dropped_buffers} late {self.late_buffers}"
               if self.dropped_buffers or self.late_buffers else "")
        )


class Decoder:
    """Stateful demodulator over a stream of I/Q byte chunks."""

    def __init__(
        self,
        rate_hz: float,
        fmt: str = "cu8",
        *,
        fix_bits: int = 1,
        t_start_s: float = 0.0,
        icao_filter: repair.IcaoFilter | None = None,
        params: demod.DemodParams | None = None,
        sync: bool = True,
        first_sample: int = 0,
    ) -> None:
        """first_sample: the stream's sample clock at the first sample fed (non-zero for a
        segment of a longer stream, adsb.decode.parallel): frame times and Beast
        timestamps count from the stream's start."""
        self.rate_hz = check_rate(rate_hz)
        self.fmt = fmt
        self.bps = bytes_per_sample(fmt)
        if fix_bits not in (0, 1, 2):
            raise ValueError(f"fix_bits: {fix_bits} is not 0, 1 or 2")
        self.fix_bits = fix_bits
        self._params = (params or demod.DemodParams()).kernel()
        self.t_start_s = t_start_s
        # Not `or`: an empty filter has len 0, and would be replaced by a new one.
        self.filter = icao_filter if icao_filter is not None else repair.IcaoFilter()
        self.stats = DecodeStats()
        self._sp = self.rate_hz / 1e6
        self._look = int(math.ceil((demod.PREAMBLE_US + 112) * self._sp)) + 8
        self._min_scan = 4 * demod.NOISE_BLOCK
        self._carry = b""
        self._tail = np.zeros(0, np.float32)
        if first_sample < 0:
            raise ValueError(f"first_sample: {first_sample} is negative")
        self._tail_abs = first_sample
        self._next_abs = first_sample + 2  # phases reach 1 sample back
        # End of the last accepted frame (samples from stream start).
        self._busy_end_abs = float(first_sample)
        self._last_abs = np.array([-1e300, 0.0])  # the kernel's last output: end, score
        # Kept behind the next scan start: a frame ending under the next frame's preamble
        # may have to be found again there (demod._recover_under).
        self._back = int(math.ceil((demod.PREAMBLE_US + 120) * self._sp)) + 4
        self.sync = sync
        t1 = repair.TABLE1_112
        t2 = repair.table2_112() if fix_bits == 2 else t1
        if fix_bits == 0:
            empty = np.zeros(0, np.uint32)
            self._tabs = (empty, np.zeros((0, 2), np.int16), empty, np.zeros((0, 2), np.int16))
        else:
            self._tabs = (t1.syndromes, t1.positions, repair.TABLE1_56.syndromes,
                          repair.TABLE1_56.positions)
        self._tab2 = (t2.syndromes, t2.positions)
        self._stats_arr = np.zeros(4, np.int64)
        self._csum = demod.RunningSum()

    def feed(self, raw: bytes | bytearray | memoryview) -> list[Frame]:
        """Demodulate one chunk; return the frames whose preamble it completes."""
        t = time.thread_time()
        data = self._carry + bytes(raw) if self._carry else raw
        whole = len(data) - len(data) % self.bps
        self._carry = bytes(data[whole:])
        mag = magnitude(memoryview(data)[:whole], self.fmt) if whole else None
        if mag is not None:
            self.stats.samples += mag.size
            buf = np.concatenate((self._tail, mag)) if self._tail.size else mag
        else:
            buf = self._tail
        if buf.size < self._look + self._min_scan:
            # Too little to scan yet (tiny reads): gather, so the noise floor sees whole blocks.
            self._tail = buf
            frames = []
        else:
            frames = self._scan(buf, buf.size - self._look)
        self.stats.cpu_s += time.thread_time() - t
        return frames

    def flush(self) -> list[Frame]:
        """End of stream: scan what is left (padded) and report a partial sample.

        Feeding again afterwards starts a new stretch whose sample clock goes on from the
        end of this one (a frame cut by the end is lost, not misdated)."""
        t = time.thread_time()
        if self._carry:
            self.stats.dropped_bytes += len(self._carry)
            self._carry = b""
        end = self._tail.size
        end_abs = self._tail_abs + end
        buf = np.concatenate((self._tail, np.zeros(self._look, np.float32)))
        frames = self._scan(buf, end)
        self._tail = np.zeros(0, np.float32)
        self._tail_abs = end_abs
        self._next_abs = max(end_abs, 2)
        self.stats.cpu_s += time.thread_time() - t
        return frames

    def _sync(self, buf, c, base, start, stop, noise, t0_s, nout, out_msg, out_pos, out_rssi,
              out_fix) -> int:
        # Second pass: frames of known aircraft whose preamble was missed, found by header.
        ends = out_pos[:nout] + (demod.PREAMBLE_US + np.where(out_msg[:nout, 0] >= 128, 112, 56)) \
            * self._sp
        lo = np.concatenate(([-1e18], out_pos[:nout] - 2 * self._sp))
        hi = np.concatenate(([self._busy_end_abs - base], ends))
        order = np.argsort(lo, kind="stable")
        lo, hi = lo[order], np.maximum.accumulate(hi[order])
        n1 = demod.sync_search(buf, c, start, stop, self._sp, noise, t0_s, self.rate_hz, CRC_TABLE,
                               self.filter.keys, self.filter.times, self.filter.ttl_s,
                               lo, hi, out_msg, out_pos, out_rssi, nout)
        out_fix[nout:n1] = 0
        found = n1 - nout
        self.stats.synced += found
        self.stats.preambles += found
        self.stats.accepted += found
        allend = np.concatenate((ends, out_pos[nout:n1] + (demod.PREAMBLE_US + np.where(
            out_msg[nout:n1, 0] >= 128, 112, 56)) * self._sp))
        if allend.size:
            self._busy_end_abs = max(self._busy_end_abs, base + float(allend.max()))
        return n1

    def _frames(self, base: int, msg: np.ndarray, pos: np.ndarray, rssi: np.ndarray,
                fix: np.ndarray) -> list[Frame]:
        # The kernels' frames (starts in samples from base) as Frames, in time order (a
        # frame recovered from under its successor's preamble comes after it: sort). The
        # arithmetic is done on whole arrays, each element as Python floats would do it
        # (np.rint rounds half to even, as round does); only the level is rounded one by
        # one (round(x, 1) is correctly rounded, np.round is not).
        order = np.argsort(pos, kind="stable")
        msg = msg[order]
        start = base + pos[order]
        # Beast convention: the clock at the end of bit 56.
        tick = BEAST_CLOCK_HZ / self.rate_hz
        stamps = np.rint((start + (demod.PREAMBLE_US + 56) * self._sp) * tick).astype(np.int64)
        t_s = self.t_start_s + start / self.rate_hz
        dfs = (msg[:, 0] >> 3).tolist()
        blob = msg.tobytes()
        by_df = self.stats.by_df
        frames = []
        for i, (df, stamp, t, level, bits) in enumerate(zip(
                dfs, stamps.tolist(), t_s.tolist(), rssi[order].tolist(), fix[order].tolist(),
                strict=True)):
            by_df[df] = by_df.get(df, 0) + 1
            at = 14 * i
            frames.append(Frame(blob[at:at + (14 if df >= 16 else 7)], stamp, t,
                                round(level, 1), bits))
        return frames

    def _scan(self, buf: np.ndarray, stop: int) -> list[Frame]:
        base = self._tail_abs
        start = self._next_abs - base
        if stop <= start or buf.size < self._look:
            self._tail = buf
            return []
        noise = demod.noise_floor(buf, demod.NOISE_BLOCK, demod.NOISE_SPAN)
        cap = int(buf.size / (40 * self._sp)) + 16
        out_msg = np.zeros((cap, 14), np.uint8)
        out_pos = np.zeros(cap, np.float64)
        out_rssi = np.zeros(cap, np.float64)
        out_fix = np.zeros(cap, np.int64)
        st = self._stats_arr
        st[:] = 0
        carry = np.array([self._last_abs[0] - base, self._last_abs[1]])
        t0_s = self.t_start_s + base / self.rate_hz
        s1, p1, s5, p5 = self._tabs
        c = self._csum.of(buf)
        nout, s_next = demod.demodulate(
            buf, c, start, stop, self._sp, noise, t0_s, self.rate_hz, self._params,
            s1, p1, s5, p5, self._tab2[0], self._tab2[1], self.fix_bits == 2,
            CRC_TABLE, self.filter.keys, self.filter.times, self.filter.ttl_s,
            repair.EBIT_112, repair.EBIT_56,
            out_msg, out_pos, out_rssi, out_fix, st, carry,
        )
        self._last_abs[:] = (carry[0] + base, carry[1])
        self.stats.preambles += int(st[0])
        self.stats.accepted += int(st[1])
        self.stats.repaired += int(st[2])
        self.stats.candidates += int(st[3])
        if self.sync:
            nout = self._sync(buf, c, base, start, stop, noise, t0_s, nout,
                              out_msg, out_pos, out_rssi, out_fix)
        frames = self._frames(base, out_msg[:nout], out_pos[:nout], out_rssi[:nout],
                              out_fix[:nout])
        keep = max(min(s_next, stop) - 2 - self._back, 0)
        self._tail = buf[keep:].copy()
        self._tail_abs = base + keep
        self._next_abs = base + int(s_next)
        self.filter.expire(t0_s)
        return frames


def decode_iq(
    chunks: Iterable[bytes],
    rate_hz: float,
    fmt: str = "cu8",
    *,
    fix_bits: int = 1,
    stats: DecodeStats | None = None,
    params: demod.DemodParams | None = None,
    sync: bool = True,
    workers: int | None = None,
) -> Iterator[Frame]:
    """Yield the frames of a stream of I/Q byte chunks, in order (`stats` is filled in).

    workers=None: one Decoder over the whole stream, in this thread. A number (1 or more):
    the stream in segments on that many cores (adsb.decode.parallel), the same frames
    whatever the number."""
    if workers is not None:
        from adsb.decode.parallel import decode_iq_parallel

        yield from decode_iq_parallel(chunks, rate_hz, fmt, workers=workers, stats=stats,
                                      fix_bits=fix_bits, params=params, sync=sync)
        return
    dec = Decoder(rate_hz, fmt, fix_bits=fix_bits, params=params, sync=sync)
    if stats is not None:
        dec.stats = stats
    for chunk in chunks:
        yield from dec.feed(chunk)
    yield from dec.flush()
