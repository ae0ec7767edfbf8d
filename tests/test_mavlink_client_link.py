"""The link: connection strings, MAVLink 2 on the wire, our HEARTBEAT, target discovery,
timeouts and TCP reconnection - over real 127.0.0.1 sockets."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from helpers import wait_until
from scripted_vehicle import ScriptedVehicle

from mavlink_bridge.link import (
    Endpoint,
    LinkError,
    LinkTimeout,
    MavLink,
    mavlink_module,
    parse_connection,
)


@pytest.mark.parametrize(
    ("conn", "baud", "expected"),
    [
        ("serial:/dev/serial0:921600", None, Endpoint("/dev/serial0", 921600, "serial")),
        ("serial:/dev/ttyUSB0", 57600, Endpoint("/dev/ttyUSB0", 57600, "serial")),
        ("/dev/ttyAMA0", 115200, Endpoint("/dev/ttyAMA0", 115200, "serial")),
        ("/dev/ttyACM0", None, Endpoint("/dev/ttyACM0", 921600, "serial")),
        ("udpin:0.0.0.0:14550", None, Endpoint("udpin:0.0.0.0:14550", 921600, "udpin")),
        ("udpout:127.0.0.1:14550", None, Endpoint("udpout:127.0.0.1:14550", 921600, "udpout")),
        ("tcp:127.0.0.1:5760", None, Endpoint("tcp:127.0.0.1:5760", 921600, "tcp")),
    ],
)
def test_parse_connection(conn, baud, expected):
    assert parse_connection(conn, baud) == expected


@pytest.mark.parametrize("conn", ["", "udp", "udpin:14550", "tcp:host:", "tcp:h:70000",
                                  "serial:", "ftp://x", "127.0.0.1:14550"])
def test_parse_connection_errors(conn):
    with pytest.raises(ValueError, match="connection string"):
        parse_connection(conn)


def test_open_missing_serial_device_is_a_clear_error():
    with pytest.raises(LinkError, match="cannot open /dev/nonexistent-tty"):
        MavLink.open("serial:/dev/nonexistent-tty:57600")


def test_no_autopilot_gives_timeout():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a silent peer
    t0 = time.monotonic()
    with pytest.raises(LinkTimeout, match="no HEARTBEAT from an autopilot on udpout:127.0.0.1"):
        MavLink.open(f"udpout:127.0.0.1:{s.getsockname()[1]}", wait_heartbeat_s=0.5)
    assert time.monotonic() - t0 < 2.0
    s.close()


def test_heartbeat_is_mavlink2_onboard_controller_191():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(3.0)
    link = MavLink.open(f"udpout:127.0.0.1:{sink.getsockname()[1]}", wait_heartbeat_s=None,
                        heartbeat_rate_hz=5.0)
    try:
        data, _ = sink.recvfrom(1024)
    finally:
        link.close()
        sink.close()
    assert data[0] == 0xFD  # MAVLink 2 magic
    mav = mavlink_module().MAVLink(None)
    (msg,) = mav.parse_buffer(data)
    assert msg.get_type() == "HEARTBEAT"
    assert msg.get_srcComponent() == 191
    assert msg.type == mav_const("MAV_TYPE_ONBOARD_CONTROLLER")
    assert msg.autopilot == mav_const("MAV_AUTOPILOT_INVALID")


def mav_const(name: str) -> int:
    """A MAVLink enum value by name."""
    return getattr(mavlink_module(), name)


def test_target_discovered_and_vehicle_sees_us():
    v = ScriptedVehicle().start()
    try:
        with MavLink.open(v.conn_str, wait_heartbeat_s=5) as link:
            assert (link.target_system, link.target_component) == (1, 1)
            assert link.is_ardupilot and not link.is_px4 and link.alive
            deadline = time.monotonic() + 3
            while not v.heartbeats_seen and time.monotonic() < deadline:
                time.sleep(0.05)
    finally:
        v.stop()
    # Our sysid follows the autopilot's; component 191 as an onboard computer.
    assert v.heartbeats_seen[0] == (1, 191, mav_const("MAV_TYPE_ONBOARD_CONTROLLER"))


def test_mavlink2_even_when_mavutil_was_imported_in_mavlink1_mode():
    # A fresh interpreter without MAVLINK20 imports mavutil first (MAVLink 1), then us.
    code = textwrap.dedent("""
        import os, socket
        os.environ.pop("MAVLINK20", None)
        from pymavlink import mavutil
        assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "1.0"
        early = mavutil.mavlink_connection("udpout:127.0.0.1:9")
        from mavlink_bridge.link import MavLink, _ensure_mavlink2
        assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "2.0"
        _ensure_mavlink2(early, 1, 191)
        assert "dialects.v20" in type(early.mav).__module__
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0)); sink.settimeout(3)
        link = MavLink.open("udpout:127.0.0.1:%d" % sink.getsockname()[1],
                            wait_heartbeat_s=None, heartbeat_rate_hz=5)
        data, _ = sink.recvfrom(512)
        link.close()
        print(hex(data[0]))
    """)
    env = {k: v for k, v in __import__("os").environ.items() if k != "MAVLINK20"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0xfd"


class FlakyTcpAutopilot:
    """A TCP server that beats as an autopilot, drops the first client, then serves again."""

    def __init__(self, drop_after_s: float = 0.6):
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(2)
        self.port = self.srv.getsockname()[1]
        self.drop_after_s = drop_after_s
        self.accepted = 0
        self.stop = threading.Event()
        mod = mavlink_module()
        self.mav = mod.MAVLink(None, srcSystem=7, srcComponent=1)
        self.hb = mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR,
                                                mod.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3)
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        self.srv.settimeout(0.2)
        while not self.stop.is_set():
            try:
                conn, _ = self.srv.accept()
            except TimeoutError:
                continue
            self.accepted += 1
            t_end = time.monotonic() + (self.drop_after_s if self.accepted == 1 else 60)
            try:
                while not self.stop.is_set() and time.monotonic() < t_end:
                    conn.sendall(self.hb.pack(self.mav))
                    time.sleep(0.1)
            except OSError:
                pass
            conn.close()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2)
        self.srv.close()


def test_tcp_link_reconnects_after_the_peer_drops():
    ap = FlakyTcpAutopilot()
    try:
        link = MavLink.open(f"tcp:127.0.0.1:{ap.port}", wait_heartbeat_s=3,
                            reconnect_delay_s=0.1)
        try:
            assert link.target_system == 7
            deadline = time.monotonic() + 5
            while (link.reconnects < 1 or ap.accepted < 2) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert link.reconnects >= 1
            assert ap.accepted >= 2
            t_new = time.monotonic()
            while (link.last_heartbeat_s or 0) <= t_new and time.monotonic() < deadline:
                time.sleep(0.05)
            assert link.last_heartbeat_s > t_new  # beats flow on the new connection
            assert link.alive
        finally:
            link.close()
    finally:
        ap.close()


def test_serial_connection_string_through_pyserial_on_a_pty():
    import os

    master, slave = os.openpty()
    path = os.ttyname(slave)
    mod = mavlink_module()
    ap = mod.MAVLink(None, srcSystem=3, srcComponent=1)
    hb = mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR, mod.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
    link = MavLink.open(f"serial:{path}:57600", wait_heartbeat_s=None, heartbeat_rate_hz=10.0)
    try:
        assert link.endpoint == Endpoint(path, 57600, "serial")
        deadline = time.monotonic() + 5
        while link.target_system is None and time.monotonic() < deadline:
            os.write(master, hb.pack(ap))
            time.sleep(0.05)
        assert (link.target_system, link.target_component, link.is_px4) == (3, 1, True)
        parser = mod.MAVLink(None)
        ours = []
        while not any(m.get_srcSystem() == 3 for m in ours) and time.monotonic() < deadline:
            ours += [m for m in parser.parse_buffer(os.read(master, 4096)) or ()
                     if m.get_type() == "HEARTBEAT"]
        # Component 191 throughout; the system ID follows the autopilot's once it is known.
        assert ours and all(m.get_srcComponent() == 191 for m in ours)
        assert ours[-1].get_srcSystem() == 3
    finally:
        link.close()
        os.close(master)
        os.close(slave)


def test_a_lagging_subscription_stays_bounded():
    v = ScriptedVehicle().start()
    try:
        with MavLink.open(v.conn_str, wait_heartbeat_s=5) as link:
            sub = link.subscribe(("HEARTBEAT", "MISSION_CURRENT"), maxsize=3)
            # Messages keep arriving and nobody reads: the oldest go, counted.
            wait_until(lambda: sub.dropped >= 3, 20, "three messages to be dropped")
            assert sub.queue.qsize() == 3
            sub.close()
    finally:
        v.stop()


def test_a_listener_runs_on_the_reader_and_its_failure_stops_nothing():
    v = ScriptedVehicle().start()
    try:
        with MavLink.open(v.conn_str, wait_heartbeat_s=5) as link:
            got: list[str] = []
            threads: set[str] = set()

            def fail(msg) -> None:
                raise ValueError("a bad listener")

            def keep(msg) -> None:
                got.append(msg.get_type())
                threads.add(threading.current_thread().name)

            bad = link.listen(["HEARTBEAT"], fail)
            good = link.listen(["HEARTBEAT"], keep)
            sub = link.subscribe(["HEARTBEAT"])
            # The main thread is busy elsewhere (it never reads): the listener is fed anyway.
            wait_until(lambda: bad.errors >= 2 and len(got) >= 2, 20, "two heartbeats")
            assert sub.get(5) is not None  # the queue beside it still fills
            assert threading.current_thread().name not in threads
            n = len(got)
            good.close()
            wait_until(lambda: bad.errors >= 4, 20, "more heartbeats")
            assert len(got) <= n + 1  # closed: at most one in flight when it was closed
            bad.close()
            sub.close()
    finally:
        v.stop()
