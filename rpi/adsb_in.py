"""ADS-B IN for the service: the configured source in a thread, frames handed to the main loop.

Sources are adsb.decode's: file replay and the RTL-SDR go through the I/Q pipeline, Beast/AVR
feeds through the network clients. A dongle that goes away mid-run (unplugged, USB error) is
reported and re-opened every `radio.retry_s`; at start-up a missing dongle is an error, so a
wrong set-up shows at once.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import threading
import time
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

from adsb.decode.parallel import check_workers
from adsb.decode.pipeline import DecodeStats, decode_iq
from adsb.decode.sources import RtlSdrSource, SourceError, file_chunks
from adsb.iq_formats import bytes_per_sample
from adsb.types import Frame
from rpi.config import RadioConfig

if TYPE_CHECKING:
    from adsb.net.client import FeedClient

log = logging.getLogger("adsb_bridge.adsb_in")


class AdsbInError(RuntimeError):
    """The source cannot be opened at start-up; the message says why."""


class AdsbIn:
    """Runs one source; frames wait in `frames` (a bounded queue) for the service loop."""

    def __init__(self, radio: RadioConfig, max_queue: int = 100_000) -> None:
        self.radio = radio
        self.workers = check_workers(radio.workers)  # I/Q decoding threads
        self.frames: queue.Queue[Frame] = queue.Queue(max_queue)
        self.stats = DecodeStats(workers=self.workers)  # with dropped and late buffers
        self.state = "starting"
        self.eof = threading.Event()  # file replay finished
        self.dropped_frames = 0  # the loop fell behind and the queue was full
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sdr: RtlSdrSource | None = None
        self._feed: FeedClient | None = None
        self._dropped_before = 0  # samples dropped by dongles opened earlier

    @property
    def feed_state(self) -> str:
        """The state, with a network feed's connection taken into account."""
        f = self._feed
        if f is not None and self.state == "ok" and f.connects <= f.disconnects:
            return "feed lost - retrying" if f.disconnects else "connecting"
        return self.state

    @property
    def dropped_samples(self) -> int:
        """I/Q samples lost between the dongle and the demodulator (2 bytes a sample)."""
        now = self._sdr.queue.dropped_bytes // 2 if self._sdr is not None else 0
        return self._dropped_before + now

    def open(self) -> AdsbIn:
        """Open the source now, so that a missing dongle fails the start with its reason."""
        r = self.radio
        if r.source == "rtlsdr":
            try:
                self._sdr = self._open_sdr()
            except SourceError as e:
                raise AdsbInError(str(e)) from None
        elif r.source == "file":
            if r.file is None or not r.file.is_file():
                raise AdsbInError(f"radio.file: no such file: {r.file}")
        return self

    def _open_sdr(self) -> RtlSdrSource:
        r = self.radio
        return RtlSdrSource(r.device, r.rate_hz, r.gain_db, r.ppm, stats=self.stats).open()

    def start(self) -> AdsbIn:
        """Start the reader thread."""
        self._thread = threading.Thread(target=self._run, name="adsb-in", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop reading and release the dongle or the socket."""
        self._stop.set()
        if self._feed is not None:
            self._feed.close()
        if self._sdr is not None:
            self._sdr.close()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def drain(self, limit: int = 50_000) -> list[Frame]:
        """The frames received since the last call (at most `limit`)."""
        out: list[Frame] = []
        try:
            while len(out) < limit:
                out.append(self.frames.get_nowait())
        except queue.Empty:
            pass
        return out

    def _put(self, frames: Iterable[Frame]) -> None:
        for f in frames:
            if self._stop.is_set():
                return
            try:
                self.frames.put_nowait(f)
            except queue.Full:
                self.dropped_frames += 1

    def _run(self) -> None:
        r = self.radio
        try:
            if r.source == "file":
                assert r.file is not None  # parse_config requires radio.file for this source
                self.state = "replaying"
                self._put(decode_iq(self._paced(file_chunks(r.file)), r.rate_hz, r.format,
                                    stats=self.stats, workers=self.workers))
                self.state = "replay done"
                self.eof.set()
            elif r.source == "rtlsdr":
                self._run_sdr()
            else:
                self._run_feed()
        except Exception as e:  # a reader failure is reported, the service goes on
            self.state = f"failed: {e}"
            log.error("ADS-B IN stopped: %s", e)
            self.eof.set()

    def _paced(self, chunks: Iterator[bytes]) -> Iterator[bytes]:
        """File chunks, at the sample rate when radio.realtime is set; stops on stop()."""
        r = self.radio
        bps = bytes_per_sample(r.format)
        t0, sent = time.monotonic(), 0
        for c in chunks:
            if self._stop.is_set():
                return
            yield c
            sent += len(c) // bps
            if r.realtime:
                wait = t0 + sent / r.rate_hz - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    return

    def _run_sdr(self) -> None:
        r = self.radio
        while not self._stop.is_set():
            sdr = self._sdr
            if sdr is None:
                try:
                    sdr = self._sdr = self._open_sdr()
                    log.warning("RTL-SDR device %d is back", r.device)
                except SourceError as e:
                    self.state = "no dongle - retrying"
                    log.warning("%s; retrying in %g s", e, r.retry_s)
                    self._stop.wait(r.retry_s)
                    continue
            self.state = "ok"
            # The pipeline stamps seconds since the stream started; the table wants one clock.
            t_open = time.time()
            try:
                self._put(dataclasses.replace(f, t_s=t_open + f.t_s)
                          for f in decode_iq(iter(sdr), r.rate_hz, "cu8", stats=self.stats,
                                             workers=self.workers))
            except SourceError as e:
                log.warning("%s", e)
            self._dropped_before += sdr.queue.dropped_bytes // 2
            self._sdr = None
            if not self._stop.is_set():
                self.state = "dongle lost - retrying"
                log.warning("RTL-SDR stopped delivering samples; re-opening in %g s", r.retry_s)
                self._stop.wait(r.retry_s)

    def _run_feed(self) -> None:
        from adsb.net.client import avr_frames, beast_frames

        r = self.radio
        make = beast_frames if r.source == "beast" else avr_frames
        feed = make(r.host, r.port, backoff_s=min(1.0, r.retry_s), max_backoff_s=r.retry_s)
        self._feed = feed
        self.state = "ok"
        self._put(self._counted(feed))

    def _counted(self, frames: Iterable[Frame]) -> Iterator[Frame]:
        for f in frames:
            self.stats.accepted += 1
            yield f


class PushedFrames(AdsbIn):
    """A frame source fed by the caller (`push`): a simulated antenna whose decoder runs
    elsewhere (the fleet's shared channel). Nothing to open; the service drains it as any."""

    def __init__(self, radio: RadioConfig, max_queue: int = 100_000) -> None:
        super().__init__(radio, max_queue)
        self.state = "ok"

    def open(self) -> AdsbIn:
        return self

    def start(self) -> AdsbIn:
        return self

    def stop(self) -> None:
        self._stop.set()

    def push(self, frames: Iterable[Frame]) -> None:
        """Frames decoded for this receiver (from any thread)."""
        for f in frames:
            self.stats.accepted += 1
            try:
                self.frames.put_nowait(f)
            except queue.Full:
                self.dropped_frames += 1
