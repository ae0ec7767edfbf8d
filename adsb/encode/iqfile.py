"""Streaming I/Q files: an atomic writer, and the renderer of a frame schedule to samples.

Memory stays bounded: samples are produced and written one chunk at a time, however long the
track. The output appears under its name only when complete (temp file, then rename), so a
failure or Ctrl-C leaves no partial file behind.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from adsb.encode.ppm import lead_samples_for, modulate_frame, to_bytes
from adsb.encode.schedule import ScheduledFrame
from adsb.iq_formats import check_format
from adsb.limits import MAX_RATE_HZ, MIN_RATE_HZ


def output_problem(path: str | os.PathLike[str]) -> str | None:
    """Why `path` cannot be written as a new file, or None: checked before any work is done.

    A missing folder, a directory in the file's place or a folder without write permission
    would otherwise fail only at the end, after the whole output was made.
    """
    p = Path(path)
    try:
        if str(path).endswith(os.sep) or p.is_dir():
            return f"{p} is a directory; give a file name"
        folder = p.parent if str(p.parent) else Path(".")
        if not folder.exists():
            return f"folder {folder} does not exist"
        if not folder.is_dir():
            return f"{folder} is not a folder"
    except OSError as e:  # a name over NAME_MAX, a loop of links: stat itself refuses
        return f"{_short(p)}: {e.strerror or e}"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"no permission to write in {folder}"
    return None


def _short(p: Path, keep: int = 60) -> str:
    """A path for an error line: a 400-character name is cut to its ends."""
    s = str(p)
    return s if len(s) <= keep else f"{s[:keep // 2]}...{s[-keep // 2:]}"


class AtomicFile:
    """A binary file written to a temp name beside `path` and renamed on a clean exit.

    The temp file is removed on any exception (SIGINT, and SIGTERM through the dispatcher's
    handler, arrive as exceptions), and when the final rename itself fails.
    """

    def __init__(self, path: str | os.PathLike[str], mode: str = "wb") -> None:
        self.path = Path(path)
        self.mode = mode
        self._tmp: Path | None = None
        self.fh: IO[Any] | None = None

    def __enter__(self):  # noqa: ANN204 - returns the open file object
        directory = self.path.parent if str(self.path.parent) else Path(".")
        fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part", dir=directory)
        self._tmp = Path(name)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; a normal file follows the umask
        self.fh = os.fdopen(fd, self.mode)
        return self.fh

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        assert self.fh is not None and self._tmp is not None
        try:
            self.fh.close()
            if exc_type is None:
                os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)  # gone already after a successful rename


class IQWriter:
    """Context manager writing complex samples as cu8, cs8 or cf32, atomically."""

    def __init__(self, path: str | os.PathLike[str], rate_hz: float, fmt: str) -> None:
        check_format(fmt)
        if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:  # also false for NaN
            raise ValueError(f"rate_hz: must be within [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] "
                             f"(2 to 100 Msps), got {rate_hz!r}")
        self.path = Path(path)
        self.rate_hz = float(rate_hz)
        self.fmt = fmt
        self.samples_written = 0
        self._atomic = AtomicFile(self.path)
        self._fh = None

    def __enter__(self) -> IQWriter:
        self._fh = self._atomic.__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._atomic.__exit__(exc_type, exc, tb)

    def write(self, samples: np.ndarray) -> None:
        """Append complex samples (1.0 = full scale)."""
        assert self._fh is not None, "use IQWriter as a context manager"
        self._fh.write(to_bytes(samples, self.fmt))
        self.samples_written += len(samples)


@dataclass
class RenderStats:
    """What render_iq wrote."""

    frames: int = 0
    samples: int = 0


def render_iq(
    frames: Iterable[ScheduledFrame],
    writer: IQWriter,
    *,
    rng: np.random.Generator | None = None,
    t0_s: float = 0.0,
    t_end_s: float | None = None,
    amplitude: float | Mapping[int, float] = 0.5,
    noise_rms: float = 0.0,
    random_phase: bool = True,
    chunk_samples: int = 1 << 18,
    rise_us: float = 0.1,
    bandwidth_hz: float | None = None,
    tail_s: float = 300e-6,
) -> RenderStats:
    """Render time-ordered frames into `writer`: each burst starts at (t_s - t0_s) * rate.

    Between bursts there is complex Gaussian noise of `noise_rms` per component (or silence).
    With an `rng`, each burst gets a random carrier phase, as from an unsynchronised
    transmitter. The file ends at t_end_s, or `tail_s` after the last burst ends (receivers
    look ahead of a preamble by a whole reply). Bounded memory.
    `amplitude` may map ICAO address to amplitude: aircraft at different ranges are heard at
    different levels, so that in an overlap the stronger reply can survive, as on the air.
    """
    rate = writer.rate_hz
    levels = amplitude if isinstance(amplitude, Mapping) else None
    if (noise_rms > 0 or random_phase) and rng is None:
        if noise_rms > 0:
            raise ValueError("rng: a seeded numpy Generator is needed for noise")
        random_phase = False
    lead = lead_samples_for(rate, rise_us=rise_us, bandwidth_hz=bandwidth_hz)
    max_burst = lead + math.ceil(130e-6 * rate) + 8
    buf = np.zeros(chunk_samples + max_burst, dtype=np.complex64)
    start = 0  # absolute sample index of buf[0]
    used = 0  # samples of buf holding signal that must be written
    stats = RenderStats()

    def flush(n: int) -> None:
        nonlocal start, used
        out = buf[:n]
        if noise_rms > 0:
            assert rng is not None  # checked on entry
            noise = rng.standard_normal(2 * n, dtype=np.float32) * np.float32(noise_rms)
            out = out + noise.view(np.complex64)
        writer.write(out)
        stats.samples += n
        buf[: buf.size - n] = buf[n:].copy()
        buf[buf.size - n:] = 0
        start += n
        used = max(0, used - n)

    last_t = -math.inf
    for f in frames:
        if f.t_s < last_t:
            raise ValueError(f"t_s: frames must be in time order ({f.t_s} after {last_t})")
        last_t = f.t_s
        pos = (f.t_s - t0_s) * rate
        if pos < 0:
            raise ValueError(f"t_s: frame at {f.t_s} s starts before t0_s={t0_s} s")
        if t_end_s is not None and f.t_s > t_end_s:
            break
        i0 = math.floor(pos)
        first = i0 - lead
        while first - start >= chunk_samples:
            flush(chunk_samples)
        phase = float(rng.uniform(0.0, 2.0 * math.pi)) if rng is not None and random_phase else 0.0
        if isinstance(amplitude, int | float):
            amp = float(amplitude)
        elif levels is not None and f.icao in levels:
            amp = float(levels[f.icao])
        else:
            raise ValueError(f"amplitude: no level for ICAO {f.icao:06X}")
        burst = modulate_frame(f.data, rate, frac_offset=pos - i0, amplitude=amp,
                               phase_rad=phase, rise_us=rise_us, bandwidth_hz=bandwidth_hz,
                               lead_samples=lead)
        a = first - start
        if a < 0:  # a burst right at t0_s: the file starts inside its leading edge
            burst, a = burst[-a:], 0
        buf[a:a + burst.size] += burst
        used = max(used, a + burst.size)
        stats.frames += 1
    if t_end_s is None:
        end = used + (math.ceil(tail_s * rate) if stats.frames else 0)
    else:
        end = max(0, math.ceil((t_end_s - t0_s) * rate) - start)
    while end > 0:
        n = min(end, chunk_samples)
        flush(n)
        end -= n
    return stats
