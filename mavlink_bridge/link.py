"""A MAVLink 2 link to one autopilot: connection strings, our HEARTBEAT, target discovery,
subscriptions, timeouts and reconnection."""

from __future__ import annotations

import importlib
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypeVar

# pymavlink picks MAVLink 1 or 2 at import, from this variable; set it before the import so
# the `mission_type` extension fields go on the wire.
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20.ardupilotmega import MAV_COMP_ID_ONBOARD_COMPUTER  # noqa: E402

if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "1.0") != "2.0":
    # mavutil was imported before us in MAVLink 1 mode; now that MAVLINK20 is set its
    # mavlink20() says True, so switch its module too or mavwp & co. would be inconsistent.
    mavutil.set_dialect(getattr(mavutil, "current_dialect", None) or "ardupilotmega")

if TYPE_CHECKING:
    from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

log = logging.getLogger(__name__)

DEFAULT_BAUD = 921600


class LinkError(RuntimeError):
    """The link could not be opened or used."""


class LinkTimeout(LinkError, TimeoutError):
    """An expected message did not arrive in time."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string: what pymavlink gets and whether it is a stream."""

    device: str  # the string pymavlink's mavlink_connection() takes
    baud: int
    kind: str  # "serial", "udpin", "udpout", "tcp", "tcpin"

    @property
    def stream(self) -> bool:
        """True for transports that can be re-opened after they drop (serial, TCP)."""
        return self.kind in ("serial", "tcp")


def parse_connection(conn_str: str, baud: int | None = None) -> Endpoint:
    """Parse `serial:/dev/X:BAUD`, a bare device path, `udpin:`, `udpout:`, `tcp:`, `tcpin:`."""
    s = conn_str.strip()
    if not s:
        raise ValueError("connection string: empty")
    if s.startswith("serial:"):
        rest = s[len("serial:"):]
        dev, sep, tail = rest.rpartition(":")
        if sep and tail.isdigit():
            return Endpoint(dev, int(tail), "serial")
        if not rest:
            raise ValueError(f"connection string {conn_str!r}: no serial device")
        return Endpoint(rest, baud or DEFAULT_BAUD, "serial")
    for prefix in ("udpin:", "udpout:", "tcpin:", "tcp:"):
        if s.startswith(prefix):
            host, sep, port = s[len(prefix):].rpartition(":")
            if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(f"connection string {conn_str!r}: expected {prefix}HOST:PORT")
            return Endpoint(s, baud or DEFAULT_BAUD, prefix[:-1])
    if s.startswith("/") or s.startswith("COM"):
        return Endpoint(s, baud or DEFAULT_BAUD, "serial")
    raise ValueError(
        f"connection string {conn_str!r}: use serial:/dev/ttyX:BAUD, a device path with --baud, "
        "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT"
    )


def mavlink_module() -> ModuleType:
    """The MAVLink 2 dialect module that our messages are built from."""
    mod = mavutil.mavlink
    if getattr(mod, "WIRE_PROTOCOL_VERSION", "1.0") == "2.0":
        return mod
    dialect = getattr(mavutil, "current_dialect", "ardupilotmega") or "ardupilotmega"
    return importlib.import_module(f"pymavlink.dialects.v20.{dialect}")


def _ensure_mavlink2(conn, source_system: int, source_component: int) -> None:
    """Make `conn` speak MAVLink 2 even if mavutil was first imported in MAVLink 1 mode."""
    if conn.WIRE_PROTOCOL_VERSION == "2.0":
        return
    mod = mavlink_module()
    conn.mav = mod.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"


class Subscription:
    """A queue of received messages of some types, filled by the link's reader thread.

    Bounded: a reader that falls behind loses the oldest messages (counted in `dropped`), so a
    forgotten long-lived subscription cannot grow memory without limit.
    """

    def __init__(self, link: MavLink, types: Iterable[str], maxsize: int = 10000):
        self._link = link
        self.types = frozenset(types)
        self.queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self.dropped = 0

    def put(self, msg: MAVLink_message) -> None:
        """Queue one message (reader thread), dropping the oldest when full."""
        while True:
            try:
                self.queue.put_nowait(msg)
                return
            except queue.Full:
                try:
                    self.queue.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass

    def get(self, timeout_s: float) -> MAVLink_message | None:
        """The next message, or None after `timeout_s`."""
        try:
            return self.queue.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return None

    def close(self) -> None:
        """Stop receiving."""
        self._link._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Listener(Subscription):
    """A function called with each received message of some types, on the link's reader
    thread: for what must keep pace with the vehicle's stream whatever the caller's own
    thread is doing (a blocking mission transfer). It must be quick; an exception it raises
    is counted (`errors`), logged the first time and every 1000th, and the reader goes on."""

    def __init__(self, link: MavLink, types: Iterable[str],
                 fn: Callable[[MAVLink_message], None]):
        super().__init__(link, types, maxsize=1)
        self._fn = fn
        self.errors = 0

    def put(self, msg: MAVLink_message) -> None:
        try:
            self._fn(msg)
        except Exception:  # the reader thread serves every other subscriber too
            self.errors += 1
            if self.errors == 1 or self.errors % 1000 == 0:  # not a traceback per message
                log.exception("listener for %s failed (%d so far)",
                              "/".join(sorted(self.types)), self.errors)


S = TypeVar("S", bound=Subscription)


class MavLink:
    """One MAVLink 2 connection to an autopilot, with a reader thread and our own HEARTBEAT.

    Threads: the reader receives, tracks the target's heartbeat and feeds subscriptions; a
    heartbeat thread sends ours at `heartbeat_rate_hz`. Sends are serialised by a lock, because
    pymavlink's packet sequence counter is not thread safe.
    """

    def __init__(
        self,
        endpoint: Endpoint,
        *,
        source_system: int = 1,
        source_component: int = MAV_COMP_ID_ONBOARD_COMPUTER,
        heartbeat_rate_hz: float = 1.0,
        link_timeout_s: float = 3.0,
        reconnect_delay_s: float = 0.5,
        target_system: int | None = None,
        target_component: int | None = None,
    ):
        self.endpoint = endpoint
        self.source_system = source_system
        self.source_component = source_component
        self.heartbeat_rate_hz = heartbeat_rate_hz
        self.link_timeout_s = link_timeout_s
        self.reconnect_delay_s = reconnect_delay_s
        self._pinned_system = target_system
        self._pinned_component = target_component
        self.target_system: int | None = target_system
        self.target_component: int | None = target_component
        self.autopilot: int | None = None  # MAV_AUTOPILOT of the target
        self.vehicle_type: int | None = None  # MAV_TYPE of the target
        self.last_heartbeat = None  # the target's latest HEARTBEAT message
        self.last_heartbeat_s: float | None = None
        self.last_rx_s: float | None = None
        self.reconnects = 0
        self.mav = mavlink_module()
        self._conn = None
        self._send_lock = threading.Lock()
        self._subs_lock = threading.Lock()
        self._subs: list[Subscription] = []
        self._target_found = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # -- opening and closing -------------------------------------------------------------

    @classmethod
    def open(
        cls,
        conn_str: str,
        *,
        baud: int | None = None,
        wait_heartbeat_s: float | None = 10.0,
        **kwargs: Any,
    ) -> MavLink:
        """Open `conn_str`, start the threads and (unless None) wait for the autopilot."""
        link = cls(parse_connection(conn_str, baud), **kwargs)
        link.start()
        if wait_heartbeat_s is not None:
            try:
                link.wait_target(wait_heartbeat_s)
            except BaseException:
                link.close()
                raise
        return link

    def start(self) -> None:
        """Connect and start the reader and heartbeat threads."""
        self._connect()
        for name, fn in (("mavlink-rx", self._rx_loop), ("mavlink-hb", self._hb_loop)):
            t = threading.Thread(target=fn, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        """Stop the threads and close the connection."""
        self._stop.set()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads.clear()
        self._disconnect()

    def __enter__(self) -> MavLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _connect(self) -> None:
        ep = self.endpoint
        try:
            if ep.kind == "tcp":
                # One try per call: reconnection is our loop's job, not pymavlink's sleep loop.
                conn = mavutil.mavlink_connection(
                    ep.device, source_system=self.source_system,
                    source_component=self.source_component, retries=0,
                )
            else:
                conn = mavutil.mavlink_connection(
                    ep.device, baud=ep.baud, source_system=self.source_system,
                    source_component=self.source_component,
                )
        except Exception as exc:  # pymavlink raises bare socket/serial errors
            raise LinkError(f"cannot open {ep.device}: {exc}") from exc
        _ensure_mavlink2(conn, self.source_system, self.source_component)
        if ep.kind == "tcp":
            # pymavlink prints and retries on EOF; a dropped stream is ours to handle.
            conn.handle_eof = _raise_dropped
            conn.handle_disconnect = _raise_dropped
        self._conn = conn
        self.last_rx_s = None

    def _disconnect(self) -> None:
        with self._send_lock:  # never close under a sender's feet
            conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # closing a dead port may fail again; nothing to do
                pass

    # -- target --------------------------------------------------------------------------

    def wait_target(self, timeout_s: float) -> tuple[int, int]:
        """Wait for the autopilot's HEARTBEAT; return its (system, component)."""
        if not self._target_found.wait(timeout_s):
            raise LinkTimeout(
                f"no HEARTBEAT from an autopilot on {self.endpoint.device} within {timeout_s:g} s"
            )
        # _target_found is set only after both are known (see _note_heartbeat).
        assert self.target_system is not None and self.target_component is not None
        return self.target_system, self.target_component

    @property
    def is_ardupilot(self) -> bool:
        """True when the target's HEARTBEAT says MAV_AUTOPILOT_ARDUPILOTMEGA."""
        return self.autopilot == self.mav.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def is_px4(self) -> bool:
        """True when the target's HEARTBEAT says MAV_AUTOPILOT_PX4."""
        return self.autopilot == self.mav.MAV_AUTOPILOT_PX4

    @property
    def alive(self) -> bool:
        """True while the target's HEARTBEAT is newer than `link_timeout_s`."""
        t = self.last_heartbeat_s
        return t is not None and time.monotonic() - t < self.link_timeout_s

    def _is_autopilot_heartbeat(self, msg) -> bool:
        mav = self.mav
        if msg.autopilot == mav.MAV_AUTOPILOT_INVALID:
            return False
        if msg.type in (mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER):
            return False
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if self._pinned_system is not None and src_sys != self._pinned_system:
            return False
        if self._pinned_component is not None and src_comp != self._pinned_component:
            return False
        return True

    def _note_heartbeat(self, msg) -> None:
        if not self._is_autopilot_heartbeat(msg):
            return
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if self.target_system is None or (
            # Prefer the autopilot component (1) when several components beat.
            src_sys == self.target_system and src_comp == 1 and self.target_component != 1
        ):
            self.target_system, self.target_component = src_sys, src_comp
            log.info("autopilot is system %d component %d", src_sys, src_comp)
        if (src_sys, src_comp) != (self.target_system, self.target_component):
            return
        self.autopilot = msg.autopilot
        self.vehicle_type = msg.type
        self.last_heartbeat = msg
        self.last_heartbeat_s = time.monotonic()
        if self.source_system != src_sys and self._conn is not None:
            # An onboard computer shares the vehicle's system ID (component 191 tells us apart).
            self.source_system = src_sys
            self._conn.mav.srcSystem = src_sys
        self._target_found.set()

    # -- sending -------------------------------------------------------------------------

    def send(self, msg: MAVLink_message) -> None:
        """Send one pymavlink message object (built with `link.mav.MAVLink_x_message`)."""
        with self._send_lock:
            conn = self._conn
            if conn is None:
                raise LinkError(f"{self.endpoint.device}: link is down")
            try:
                conn.mav.send(msg)
            except (OSError, ValueError) as exc:  # ValueError: pyserial on a closed port
                raise LinkError(f"{self.endpoint.device}: send failed: {exc}") from exc

    def send_many(self, msgs: Iterable) -> None:
        """Send several messages under one lock (cheaper for bursts such as ADSB_VEHICLE)."""
        with self._send_lock:
            conn = self._conn
            if conn is None:
                raise LinkError(f"{self.endpoint.device}: link is down")
            try:
                for m in msgs:
                    conn.mav.send(m)
            except (OSError, ValueError) as exc:
                raise LinkError(f"{self.endpoint.device}: send failed: {exc}") from exc

    def _send_heartbeat(self) -> None:
        mav = self.mav
        hb = mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
            mav.MAV_STATE_ACTIVE, 3,
        )
        try:
            self.send(hb)
        except LinkError:
            pass  # the reader thread reconnects; the next beat goes out then

    # -- receiving -----------------------------------------------------------------------

    def subscribe(self, types: Iterable[str], maxsize: int = 10000) -> Subscription:
        """Receive every later message of these types (use as a context manager)."""
        return self._add(Subscription(self, types, maxsize))

    def listen(self, types: Iterable[str], fn: Callable[[MAVLink_message], None]) -> Listener:
        """Call fn with every later message of these types, on the reader thread (close() the
        returned Listener to stop)."""
        return self._add(Listener(self, types, fn))

    def _add(self, sub: S) -> S:
        with self._subs_lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def wait(self, types: Iterable[str], timeout_s: float,
             condition: Callable[[Any], bool] | None = None) -> Any:
        """Wait for one message of `types` (optionally matching `condition`), else LinkTimeout."""
        types = list(types)
        deadline = time.monotonic() + timeout_s
        with self.subscribe(types) as sub:
            while True:
                msg = sub.get(deadline - time.monotonic())
                if msg is None:
                    raise LinkTimeout(f"no {'/'.join(types)} within {timeout_s:g} s")
                if condition is None or condition(msg):
                    return msg

    def _dispatch(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            self._note_heartbeat(msg)
        if self.target_system is not None and msg.get_srcSystem() != self.target_system:
            return
        with self._subs_lock:
            subs = [s for s in self._subs if mtype in s.types]
        for s in subs:
            s.put(msg)

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            if conn is None:
                self._try_reconnect()
                continue
            try:
                msg = conn.recv_match(blocking=True, timeout=0.1)
            except Exception as exc:  # socket/serial errors surface as many types
                if self._stop.is_set():
                    return
                log.warning("%s dropped: %s", self.endpoint.device, exc)
                self._disconnect()
                continue
            now = time.monotonic()
            if msg is None:
                # A silent stream (unplugged cable, dead TCP peer) gets re-opened.
                if (self.endpoint.stream and self.last_rx_s is not None
                        and now - self.last_rx_s > self.link_timeout_s):
                    log.warning("%s silent for %.1f s; reconnecting", self.endpoint.device,
                                now - self.last_rx_s)
                    self._disconnect()
                continue
            if msg.get_type() == "BAD_DATA":
                continue
            self.last_rx_s = now
            self._dispatch(msg)

    def _try_reconnect(self) -> None:
        self._stop.wait(self.reconnect_delay_s)
        if self._stop.is_set():
            return
        try:
            self._connect()
        except LinkError as exc:
            log.info("reconnect failed: %s", exc)
            return
        self.reconnects += 1
        log.warning("%s reconnected (%d)", self.endpoint.device, self.reconnects)

    def _hb_loop(self) -> None:
        period = 1.0 / self.heartbeat_rate_hz if self.heartbeat_rate_hz > 0 else None
        while not self._stop.is_set():
            if period is not None and self._conn is not None:
                self._send_heartbeat()
            self._stop.wait(period or 0.5)


def _raise_dropped() -> None:
    raise ConnectionError("connection closed by peer")
