"""Own-ship ADS-B OUT: autopilot telemetry -> OwnState -> the encoder's scheduler -> a sink.

The default sink is a file. Transmitting on 1090 MHz needs an authorisation; the `stdout` and
`tcp-*` sinks only hand the frames or samples to another program (see docs/rpi.md).
"""

from __future__ import annotations

import logging
import math
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from adsb.encode.config import EncoderConfig
from adsb.encode.iqfile import IQWriter
from adsb.encode.ppm import to_bytes
from adsb.encode.schedule import ScheduledFrame, schedule
from adsb.net.avr import format_avr
from adsb.net.server import OutputServers
from adsb.types import Frame, OwnState
from adsb.units import M_PER_FT, MPS_PER_FPM, MPS_PER_KT
from rpi.config import OwnshipConfig
from rpi.iq_stream import ContinuousIQ, PacedStream

log = logging.getLogger("adsb_bridge.ownship")



def ownstate_from_global_position(msg: Any, icao: int, callsign: str | None, t_s: float,
                                  category: int = 0) -> OwnState:
    """GLOBAL_POSITION_INT (degE7, mm, cm/s NED) -> an OwnState for the encoder.

    Altitude is the autopilot's fused MSL altitude; it stands in for pressure altitude, as
    ADS-B OUT units on UAVs without an encoding altimeter do.
    """
    vn, ve, vd = msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0
    gs = math.hypot(vn, ve)
    track = math.degrees(math.atan2(ve, vn)) % 360.0
    if gs < 0.1 and msg.hdg != 65535:
        track = msg.hdg / 100.0 % 360.0
    alt_m = msg.alt / 1000.0
    on_ground = msg.relative_alt / 1000.0 < 0.5 and gs < 1.0 and abs(vd) < 0.3
    return OwnState(
        icao=icao, t_s=t_s, lat_deg=msg.lat / 1e7, lon_deg=msg.lon / 1e7,
        alt_ft=alt_m / M_PER_FT, gs_kt=gs / MPS_PER_KT, track_deg=track, vr_fpm=-vd / MPS_PER_FPM,
        callsign=callsign or None, on_ground=on_ground, category=category,
    )


@dataclass
class OwnshipStats:
    """What ADS-B OUT has done."""

    states: int = 0
    frames: int = 0
    rejected: int = 0  # states the encoder refused (logged with the field)
    late: int = 0  # frames an I/Q sink got after their time was written (not sent)
    last_error: str | None = None


class _States:
    """A blocking iterator of OwnStates fed from another thread; stop() ends it."""

    def __init__(self) -> None:
        self.q: queue.Queue[OwnState | None] = queue.Queue(maxsize=256)

    def put(self, s: OwnState) -> None:
        try:
            self.q.put_nowait(s)
        except queue.Full:
            pass  # the scheduler is behind; the next state supersedes this one anyway

    def stop(self) -> None:
        self.q.put(None)

    def __iter__(self) -> Iterator[OwnState]:
        while (s := self.q.get()) is not None:
            yield s


class OwnshipOut:
    """Feeds own-ship states through the DO-260B scheduler to the configured sink, in a thread."""

    def __init__(self, cfg: OwnshipConfig, rng: np.random.Generator,
                 stdout: IO[bytes] | None = None,
                 on_frame: Callable[[ScheduledFrame], None] | None = None) -> None:
        """on_frame: every scheduled frame goes to it instead of the configured sink (a
        simulated channel's transmitter; called from the sink's thread)."""
        self.cfg = cfg
        self._on_frame = on_frame
        self.rng = rng
        self.stats = OwnshipStats()
        self._stdout = stdout
        self._states = _States()
        self._last_t = -math.inf
        self._thread: threading.Thread | None = None
        self._server: OutputServers | None = None
        self._pacer: PacedStream | None = None
        self._first_t: float | None = None  # the first state's time: sample 0 of an I/Q file

    @property
    def frames_sent(self) -> int:
        """Frames written into the I/Q stream so far (stdout sink), else frames scheduled."""
        return self._pacer.iq.frames if self._pacer is not None else self.stats.frames

    @property
    def enabled(self) -> bool:
        """False for sink "none" (unless frames go to on_frame)."""
        return self.cfg.sink != "none" or self._on_frame is not None

    def start(self) -> OwnshipOut:
        """Open the sink (a TCP port binds now, so a clash is a start-up error) and start."""
        if not self.enabled:
            return self
        if self._on_frame is not None:
            self._thread = threading.Thread(target=self._run_callback, name="adsb-out-ownship",
                                            daemon=True)
            self._thread.start()
            return self
        if self.cfg.sink in ("tcp-avr", "tcp-beast"):
            avr = self.cfg.port if self.cfg.sink == "tcp-avr" else None
            beast = self.cfg.port if self.cfg.sink == "tcp-beast" else None
            self._server = OutputServers(self.cfg.host, avr_port=avr, beast_port=beast,
                                         sbs_port=None).start()
        if self.cfg.sink == "stdout":
            # Samples flow from now on, zeros until the first burst: the transmitter tool
            # reading the pipe at the sample rate never runs dry.
            out = self._stdout if self._stdout is not None else sys.stdout.buffer
            self._pacer = PacedStream(_StreamWriter(out, self.cfg.rate_hz, self.cfg.format),
                                      latency_s=self.cfg.latency_s).start()
        self._thread = threading.Thread(target=self._run, name="adsb-out-ownship", daemon=True)
        self._thread.start()
        return self

    def update(self, state: OwnState) -> None:
        """Take one own-ship state (from telemetry); states must not go back in time."""
        if not self.enabled or state.t_s < self._last_t:
            return
        self._last_t = state.t_s
        if self._first_t is None:
            self._first_t = state.t_s
        if self._pacer is not None:
            self._pacer.anchor(state.t_s)
        self.stats.states += 1
        self._states.put(state)

    def stop(self) -> None:
        """Finish the sink (a file is completed atomically) and stop the thread."""
        if self._thread is not None:
            self._states.stop()
            self._thread.join(timeout=10)
            self._thread = None
        if self._pacer is not None:
            self._pacer.stop()
            self.stats.late = self._pacer.iq.late
            self._pacer = None
        if self._server is not None:
            self._server.stop()
            self._server = None

    def _frames(self) -> Iterator[ScheduledFrame]:
        """Scheduled frames; a state the encoder refuses is reported and skipped, not fatal."""
        states = self._checked(iter(self._states))
        config = EncoderConfig(emitter_set=self.cfg.emitter[0])
        for f in schedule(states, self.rng, df=self.cfg.df, config=config):
            self.stats.frames += 1
            yield f

    def _checked(self, states: Iterator[OwnState]) -> Iterator[OwnState]:
        from adsb.encode.frames import ALL_KINDS, encode_state

        for s in states:
            try:
                encode_state(s, df=self.cfg.df, kinds=ALL_KINDS)
            except ValueError as e:
                self.stats.rejected += 1
                if str(e) != self.stats.last_error:
                    log.warning("ADS-B OUT: state refused by the encoder: %s", e)
                self.stats.last_error = str(e)
                continue
            yield s

    def _run(self) -> None:
        try:
            # parse_config requires ownship.path for the two file sinks.
            sink, path = self.cfg.sink, self.cfg.path
            if sink == "avr-file":
                assert path is not None
                self._run_avr_file(Path(path))
            elif sink == "iq-file":
                assert path is not None
                with IQWriter(path, self.cfg.rate_hz, self.cfg.format) as w:
                    self._render_file(w)
            elif sink == "stdout":
                assert self._pacer is not None
                for f in self._frames():
                    if self._pacer.error is not None:
                        raise OSError(f"stdout: {self._pacer.error}")
                    if not self._pacer.add(f):
                        self.stats.late = self._pacer.iq.late
            elif sink in ("tcp-avr", "tcp-beast"):
                assert self._server is not None
                for f in self._frames():
                    self._server.publish(Frame(data=f.data, t_s=f.t_s,
                                               timestamp_12mhz=int(f.t_s * 12e6)))
        except Exception as e:  # a sink failure must not take the service down
            self.stats.last_error = str(e)
            log.error("ADS-B OUT sink %s stopped: %s", self.cfg.sink, e)

    def _run_callback(self) -> None:
        assert self._on_frame is not None
        try:
            for f in self._frames():
                self._on_frame(f)
        except Exception as e:  # a sink failure must not take the service down
            self.stats.last_error = str(e)
            log.error("ADS-B OUT frame sink stopped: %s", e)

    def _run_avr_file(self, path: Path) -> None:
        # Line-buffered append: a reader (tail -f) sees each frame as it is scheduled.
        with open(path, "a", buffering=1, encoding="ascii") as fh:
            for f in self._frames():
                fh.write(format_avr(Frame(data=f.data, t_s=f.t_s)).decode())

    def _render_file(self, writer: IQWriter) -> None:
        """The I/Q file, as fast as frames come: sample 0 is just before the first state's
        time and every sample after it is there, zeros between bursts, until the last burst."""
        iq: ContinuousIQ | None = None
        for f in self._frames():
            if iq is None:
                assert self._first_t is not None
                iq = ContinuousIQ(writer, min(self._first_t, f.t_s) - 1e-3)
            # Frames come in time order: all before this one are placed, so write up to it.
            iq.advance_to(f.t_s - 1e-3)
            iq.add(f)
        if iq is not None:
            iq.advance_to(iq.end_of_bursts_s() + 300e-6)
            self.stats.late = iq.late


class _StreamWriter:
    """The IQWriter interface over an already open binary stream (stdout)."""

    def __init__(self, stream: IO[bytes], rate_hz: float, fmt: str) -> None:
        self.stream = stream
        self.rate_hz = float(rate_hz)
        self.fmt = fmt
        self.samples_written = 0

    def write(self, samples: np.ndarray) -> None:
        """Append complex samples."""
        self.stream.write(to_bytes(samples, self.fmt))
        self.stream.flush()
        self.samples_written += len(samples)
