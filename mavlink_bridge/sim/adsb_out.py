"""ADS-B OUT of the simulated vehicle: its states through adsb.encode, frames to a sink.

The vehicle loop hands a state snapshot to `AdsbOut.feed` every tick; every `interval_s` of
simulated time one becomes an `adsb.types.OwnState`. A thread runs the DO-260B scheduler
(`adsb.encode.schedule.schedule`) over those states and writes each frame to the sink: AVR
lines (`*8D...;`, as dump1090 port 30002) or an I/Q file through adsb.encode's renderer. The
frames carry the simulation clock, so with --speedup an I/Q file spans simulated seconds.
"""

from __future__ import annotations

import logging
import math
import queue
import sys
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING, Protocol, TextIO

import numpy as np

from adsb.types import UAV_EMITTER, OwnState
from adsb.units import M_PER_FT, MPS_PER_FPM, MPS_PER_KT

if TYPE_CHECKING:
    from mavlink_bridge.sim.autopilot import SimState

log = logging.getLogger(__name__)

DEFAULT_ICAO = 0xA0B1C2  # a placeholder; use the aircraft's assigned address in practice


class FrameSink(Protocol):
    """Where scheduled frames go."""

    def run(self, frames: Iterator) -> int:
        """Consume frames until the iterator ends; return how many were written."""
        ...


def own_state(s: SimState, icao: int, callsign: str | None, category: int = UAV_EMITTER[1],
              squawk: int | None = None) -> OwnState:
    """A SimState snapshot -> the encoder's OwnState (feet, knots, ft/min)."""
    on_ground = s.landed_state == 1 or not s.armed
    return OwnState(
        icao=icao,
        t_s=float(s.t_s),
        lat_deg=float(s.lat_deg),
        lon_deg=float(s.lon_deg),
        # No barometer model: pressure altitude is taken as MSL altitude (ISA day).
        alt_ft=float(s.alt_m) / M_PER_FT,
        alt_geom_ft=float(s.alt_m) / M_PER_FT,
        gs_kt=float(s.gs_m_s) / MPS_PER_KT,
        track_deg=float(s.track_deg) % 360.0,
        vr_fpm=float(s.vz_m_s) / MPS_PER_FPM,
        callsign=callsign,
        on_ground=on_ground,
        category=category,
        squawk=squawk,
    )


class AvrSink:
    """AVR text, one `*HEX;` line per frame (optionally with the 12 MHz `@` timestamp)."""

    def __init__(self, path: str, timestamps: bool = False) -> None:
        self.path = path
        self.timestamps = timestamps

    def run(self, frames: Iterator) -> int:
        """Write every frame as an AVR line, flushing so readers see them live."""
        out: TextIO = sys.stdout if self.path == "-" else open(self.path, "w", encoding="ascii")  # noqa: SIM115
        n = 0
        try:
            for f in frames:
                if self.timestamps:
                    ticks = int(round(f.t_s * 12e6)) & 0xFFFF_FFFF_FFFF
                    out.write(f"@{ticks:012X}{f.data.hex().upper()};\n")
                else:
                    out.write(f"*{f.data.hex().upper()};\n")
                out.flush()
                n += 1
        finally:
            if out is not sys.stdout:
                out.close()
        return n


class IqSink:
    """An I/Q file (cu8 / cs8 / cf32) rendered by adsb.encode.iqfile, written atomically."""

    def __init__(self, path: str, rate_hz: float = 2.4e6, fmt: str = "cu8",
                 noise_rms: float = 0.0, seed: int = 0) -> None:
        from adsb.encode.iqfile import IQWriter

        IQWriter(path, rate_hz, fmt)  # validates rate and format now, before the flight
        self.path, self.rate_hz, self.fmt = path, rate_hz, fmt
        self.noise_rms = noise_rms
        self.seed = seed

    def run(self, frames: Iterator) -> int:
        """Render the frames to the file; it appears complete when the vehicle stops."""
        from adsb.encode.iqfile import IQWriter, render_iq

        rng = np.random.default_rng(self.seed)
        first = next(frames, None)
        if first is None:
            return 0

        def chain() -> Iterator:
            yield first
            yield from frames

        with IQWriter(self.path, self.rate_hz, self.fmt) as w:
            # Start 1 ms before the first burst so it is preceded by (noise or) silence.
            stats = render_iq(chain(), w, rng=rng, t0_s=first.t_s - 1e-3,
                              noise_rms=self.noise_rms)
        return stats.frames


class AdsbOut:
    """Feeds vehicle states to the encoder's scheduler in a thread and frames to a sink."""

    def __init__(
        self,
        sink: FrameSink,
        *,
        icao: int = DEFAULT_ICAO,
        callsign: str | None = "SIMUAV1",
        interval_s: float = 0.2,
        seed: int = 0,
        max_queue: int = 10_000,
    ) -> None:
        from adsb.encode.config import EncoderConfig
        from adsb.encode.frames import check_icao, encode_state

        check_icao(icao)
        if not math.isfinite(interval_s) or interval_s <= 0:
            raise ValueError(f"interval_s={interval_s!r}: must be positive")
        self.sink = sink
        self.icao = icao
        self.callsign = callsign
        self.interval_s = interval_s
        self.config = EncoderConfig(emitter_set=UAV_EMITTER[0])
        self._encode_state = encode_state
        self._rng = np.random.default_rng(seed)
        self._q: queue.Queue = queue.Queue(maxsize=max_queue)
        self._last_t = -math.inf
        self.states_fed = 0
        self.states_dropped = 0
        self.frames_written = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="sim-adsb-out", daemon=True)
        self._thread.start()
        if callsign is not None:
            # Fail now, with the field named, rather than in the encoder thread later.
            probe = OwnState(icao=icao, callsign=callsign)
            encode_state(probe, kinds=("ident",), config=self.config)

    def feed(self, s: SimState) -> None:
        """Offer a vehicle state; one per interval_s of simulated time goes to the encoder."""
        if s.t_s - self._last_t < self.interval_s:
            return
        self._last_t = s.t_s
        st = own_state(s, self.icao, self.callsign)
        try:
            self._encode_state(st, config=self.config)  # bad state: drop it, never the thread
        except ValueError as e:
            self.states_dropped += 1
            log.warning("ADS-B OUT: state dropped: %s", e)
            return
        try:
            self._q.put_nowait(st)
            self.states_fed += 1
        except queue.Full:
            self.states_dropped += 1  # the sink is slower than the flight: keep flying

    def _states(self) -> Iterator[OwnState]:
        while True:
            st = self._q.get()
            if st is None:
                return
            yield st

    def _run(self) -> None:
        from adsb.encode.schedule import schedule

        def counted() -> Iterator:
            for f in schedule(self._states(), self._rng, config=self.config):
                self.frames_written += 1
                yield f

        try:
            self.sink.run(counted())
        except BaseException as e:  # noqa: BLE001 - kept for close() to report
            self.error = e
            log.error("ADS-B OUT stopped: %s", e)
            while True:  # drain so feed() never blocks
                try:
                    if self._q.get_nowait() is None:
                        break
                except queue.Empty:
                    break

    def close(self, timeout_s: float = 30.0) -> None:
        """End the state stream; the scheduler flushes its last frames and the sink closes."""
        try:
            self._q.put(None, timeout=1.0)
        except queue.Full:
            pass
        self._thread.join(timeout_s)


def open_adsb_out(spec: str, icao: str | None = None, callsign: str | None = None) -> AdsbOut:
    """Build ADS-B OUT from a CLI sink spec: 'avr:PATH', 'avr:-', 'avr-ts:PATH' or 'iq:PATH'."""
    from adsb.encode.frames import parse_icao
    from adsb.encode.iqfile import output_problem

    kind, sep, path = spec.partition(":")
    if not sep or not path:
        raise ValueError(f"--adsb-out {spec!r}: expected avr:PATH, avr-ts:PATH or iq:PATH")
    if kind == "avr":
        sink: FrameSink = AvrSink(path)
    elif kind == "avr-ts":
        sink = AvrSink(path, timestamps=True)
    elif kind == "iq":
        sink = IqSink(path)
    else:
        raise ValueError(f"--adsb-out {spec!r}: sink must be avr, avr-ts or iq")
    if path != "-" and (problem := output_problem(path)) is not None:
        raise ValueError(f"--adsb-out {spec!r}: {problem}")  # checked before the flight starts
    address = parse_icao(icao, "icao") if icao is not None else DEFAULT_ICAO
    return AdsbOut(sink, icao=address, callsign=callsign or "SIMUAV1")
