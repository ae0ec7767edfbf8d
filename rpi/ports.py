"""The sockets the service binds, checked before it starts.

readsb and dump1090 listen on the same default ports as ours (AVR 30002, SBS 30003, Beast
30005, and often a web server on 8080). On a Pi that already feeds, the second program to
start cannot bind: say so in one line that names the port and the configuration key, rather
than a socket error deep in start-up. `run --check` probes every socket the service would bind
(the outputs, the broadcast listener, the ADS-B OUT server, a listening MAVLink link).
"""

from __future__ import annotations

import errno
import socket
from typing import NamedTuple

from rpi.config import BridgeConfig, ConfigError

# The defaults another decoder on the same machine is likely to hold.
DEFAULT_PORTS = {30002: "AVR", 30003: "SBS", 30005: "Beast", 8080: "HTTP"}
OUTPUT_KEYS = ("avr_port", "beast_port", "sbs_port", "json_port")


class Listener(NamedTuple):
    """One socket the service binds at start."""

    field: str  # the configuration key that sets it
    proto: str  # "tcp" or "udp"
    host: str
    port: int


class PortHeldError(ConfigError):
    """An output port another program holds: a set-up error (exit 2), in one line."""

    def __init__(self, message: str) -> None:
        super().__init__([message])
        self.args = (message,)

    def __str__(self) -> str:
        return self.errors[0]


def output_listeners(cfg: BridgeConfig) -> list[Listener]:
    """The output servers that are on (0 turns one off)."""
    o = cfg.outputs
    return [Listener(f"outputs.{k}", "tcp", o.bind, getattr(o, k))
            for k in OUTPUT_KEYS if getattr(o, k)]


def listeners(cfg: BridgeConfig) -> list[Listener]:
    """Every socket the service binds at start."""
    out = output_listeners(cfg)
    if cfg.broadcast.listen:
        _, host, port_s = cfg.broadcast.listen.split(":")
        out.append(Listener("broadcast.listen", "udp", host, int(port_s)))
    if cfg.ownship.sink in ("tcp-avr", "tcp-beast") and cfg.ownship.port:
        out.append(Listener("ownship.port", "tcp", cfg.ownship.host, cfg.ownship.port))
    conn = cfg.mavlink.connection
    for prefix, proto in (("udpin:", "udp"), ("tcpin:", "tcp")):
        if conn.startswith(prefix):
            host, _, port_s = conn[len(prefix):].rpartition(":")
            out.append(Listener("mavlink.connection", proto, host, int(port_s)))
    return out


def held_message(key: str, host: str, port: int) -> str:
    """The one line for a port that another program holds."""
    who = ("another program (readsb or dump1090 on this machine use it by default)"
           if port in DEFAULT_PORTS else "another program")
    return (f"{key}: port {port} on {host} is already in use by {who}; "
            f"set {key} to a free port, or 0 to turn that output off")


def bind_error(proto: str, host: str, port: int) -> OSError | None:
    """The error binding proto host:port gives now, or None; the probe is closed at once.

    Binds as the servers do (TCP with SO_REUSEADDR, so a port in TIME_WAIT after our own
    restart is not "held").
    """
    kind = socket.SOCK_STREAM if proto == "tcp" else socket.SOCK_DGRAM
    try:
        infos = socket.getaddrinfo(host, port, type=kind)
    except OSError as e:
        return e
    family, _, _, _, addr = infos[0]
    with socket.socket(family, kind) as s:
        if proto == "tcp":
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as e:
            return e
    return None


def is_held(host: str, port: int, proto: str = "tcp") -> bool:
    """Whether binding host:port fails because something else holds it (other errors, such
    as a bind address that is not this machine's, are left to the start, which names them)."""
    e = bind_error(proto, host, port)
    return e is not None and e.errno == errno.EADDRINUSE


def check_ports(cfg: BridgeConfig) -> None:
    """Raise PortHeldError for the first configured output port already in use."""
    for key, _, host, port in output_listeners(cfg):
        if is_held(host, port):
            raise PortHeldError(held_message(key, host, port))


def busy_ports(cfg: BridgeConfig) -> list[str]:
    """The sockets the service would bind that cannot be bound now, each naming its field."""
    problems = []
    for key, proto, host, port in listeners(cfg):
        e = bind_error(proto, host, port)
        if e is None:
            continue
        if e.errno == errno.EADDRINUSE:
            problems.append(held_message(key, host, port) if key.startswith("outputs.") else
                            f"{key}: {proto} port {port} on {host} is already in use by "
                            "another program")
        else:
            problems.append(f"{key}: {proto} {host}:{port} cannot be bound: {e.strerror or e}")
    return problems
