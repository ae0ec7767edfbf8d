"""The ground station's broadcast: sudden obstacles, UAV counts per cell and the traffic it
decoded, JSON over UDP.

One datagram is one JSON object:
    {"obstacles": [{"id": "bird-7", "min": [x, y, z], "size": [dx, dy, dz]}],
     "uav_counts": {"27": 3},
     "traffic": [{"icao": "A10001", "lat_deg": 52.01, "lon_deg": 4.02, "alt_m": 60.0,
                  "gs_m_s": 5.0, "track_deg": 90.0, "vr_m_s": 0.0, "age_s": 1.2,
                  "category": "B6"}]}
Obstacles are in the airspace's local ENU metres; traffic is WGS84, as the ground station
decoded it (a relay of its picture, as TIS-B/ADS-R rebroadcast what a ground station hears):
`age_s` is how old its position was when sent, so no clocks need to agree; gs_m_s,
track_deg, vr_m_s and category may be null. Every key may be absent. An obstacle id sent
again replaces the earlier box; `"remove": ["bird-7"]` withdraws one. A receiver keeps the
newest report of each aircraft until it is stale.
"""

from __future__ import annotations

import json
import logging
import math
import re
import socket
from dataclasses import dataclass, field

from adsb.decode.fields import category_text
from adsb.types import Aircraft
from adsb.units import M_PER_FT, MPS_PER_FPM, MPS_PER_KT
from planner.geometry import Box
from rpi.view import aircraft_alt_m

log = logging.getLogger("adsb_bridge.broadcast")
MAX_DATAGRAM = 65507


class BroadcastError(ValueError):
    """A malformed broadcast; the message names the field."""


@dataclass(frozen=True)
class RelayedTraffic:
    """One aircraft of the ground station's picture."""

    icao: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    age_s: float  # of its position, when sent
    gs_m_s: float | None = None
    track_deg: float | None = None
    vr_m_s: float | None = None
    category: str | None = None  # DO-260B emitter category, "A0".."D7"


def relay_of(ac: Aircraft, now_s: float) -> RelayedTraffic | None:
    """One aircraft of a traffic table as the ground station relays it; None without a
    position and an altitude."""
    alt_m = aircraft_alt_m(ac)
    if ac.lat_deg is None or ac.lon_deg is None or alt_m is None:
        return None
    fix_s = ac.last_pos_s if ac.last_pos_s is not None else ac.last_seen_s
    return RelayedTraffic(
        ac.icao, ac.lat_deg, ac.lon_deg, alt_m, max(0.0, now_s - fix_s),
        gs_m_s=None if ac.gs_kt is None else ac.gs_kt * MPS_PER_KT,
        track_deg=ac.track_deg, vr_m_s=None if ac.vr_fpm is None else ac.vr_fpm * MPS_PER_FPM,
        category=_category(ac.category))


def _category(code: int | None) -> str | None:
    """A table's category byte as the broadcast names it ("B6"); None outside A0..D7."""
    text = category_text(code)
    return text if text is not None and re.fullmatch(r"[A-D][0-7]", text) else None


def relayed_aircraft(t: RelayedTraffic, now_s: float) -> Aircraft:
    """A relayed report as a traffic-table entry on the receiver's clock (position and
    altitude geometric, as sent)."""
    fix_s = now_s - t.age_s
    return Aircraft(
        t.icao, lat_deg=t.lat_deg, lon_deg=t.lon_deg, alt_geom_ft=t.alt_m / M_PER_FT,
        gs_kt=None if t.gs_m_s is None else t.gs_m_s / MPS_PER_KT, track_deg=t.track_deg,
        vr_fpm=None if t.vr_m_s is None else t.vr_m_s / MPS_PER_FPM,
        category=None if t.category is None else int(t.category, 16),  # "B6" -> 0xB6
        last_seen_s=fix_s, last_pos_s=fix_s, pos_method="relay")


class RelayedPicture:
    """The ground station's relayed traffic as a receiver keeps it: the newest report of each
    aircraft, dropped once its position is older than stale_s."""

    def __init__(self, stale_s: float) -> None:
        self.stale_s = stale_s
        self._by_icao: dict[int, Aircraft] = {}
        self.reports = 0

    def __len__(self) -> int:
        return len(self._by_icao)

    def update(self, reports: list[RelayedTraffic], now_s: float) -> None:
        for t in reports:
            ac = relayed_aircraft(t, now_s)
            old = self._by_icao.get(ac.icao)
            if old is None or (old.last_pos_s or 0.0) <= (ac.last_pos_s or 0.0):
                self._by_icao[ac.icao] = ac
            self.reports += 1

    def merged(self, own: list[Aircraft], now_s: float) -> list[Aircraft]:
        """Our own table's aircraft, and the relayed ones we do not hear fresher ourselves."""
        for icao in [k for k, a in self._by_icao.items()
                     if now_s - (a.last_pos_s or 0.0) > self.stale_s]:
            del self._by_icao[icao]
        if not self._by_icao:
            return own
        ours = {a.icao: a for a in own}
        for icao, r in self._by_icao.items():
            mine = ours.get(icao)
            if mine is None or (mine.last_pos_s or -math.inf) < (r.last_pos_s or 0.0):
                ours[icao] = r
        return list(ours.values())


@dataclass
class Broadcast:
    """One parsed datagram."""

    obstacles: dict[str, Box] = field(default_factory=dict)
    remove: list[str] = field(default_factory=list)
    uav_counts: dict[str, int] = field(default_factory=dict)
    traffic: list[RelayedTraffic] = field(default_factory=list)


def _vec(v: object, where: str) -> tuple[float, float, float]:
    if not (isinstance(v, list) and len(v) == 3
            and all(isinstance(a, int | float) and not isinstance(a, bool) for a in v)
            and all(math.isfinite(a) for a in v)):
        raise BroadcastError(f"{where}: must be a list of 3 finite numbers, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _number(v: object, where: str, lo: float, hi: float, optional: bool = False
            ) -> float | None:
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
            or not lo <= v <= hi:
        raise BroadcastError(f"{where}: must be a number in {lo:g}..{hi:g}, got {v!r}")
    return float(v)


def _traffic(t: object, where: str) -> RelayedTraffic:
    if not isinstance(t, dict):
        raise BroadcastError(f"{where}: must be an object")
    icao = t.get("icao")
    if not (isinstance(icao, str) and re.fullmatch(r"[0-9A-Fa-f]{6}", icao)):
        raise BroadcastError(f"{where}.icao: must be 6 hex digits, got {icao!r}")
    cat = t.get("category")
    if cat is not None and not (isinstance(cat, str) and re.fullmatch(r"[A-D][0-7]", cat)):
        raise BroadcastError(f"{where}.category: must be A0..D7 or null, got {cat!r}")

    def num(key: str, lo: float, hi: float, optional: bool = False) -> float | None:
        return _number(t.get(key), f"{where}.{key}", lo, hi, optional)

    lat, lon = num("lat_deg", -90, 90), num("lon_deg", -180, 180)
    alt, age = num("alt_m", -1000, 30_000), num("age_s", 0, 3600)
    assert lat is not None and lon is not None and alt is not None and age is not None
    return RelayedTraffic(int(icao, 16), lat, lon, alt, age,
                          gs_m_s=num("gs_m_s", 0, 1000, True),
                          track_deg=num("track_deg", 0, 360, True),
                          vr_m_s=num("vr_m_s", -200, 200, True), category=cat)


def parse_broadcast(payload: bytes) -> Broadcast:
    """Parse one datagram; raise BroadcastError naming the bad field."""
    try:
        doc = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BroadcastError(f"not JSON: {e}") from None
    if not isinstance(doc, dict):
        raise BroadcastError("must be a JSON object")
    out = Broadcast()
    obs = doc.get("obstacles", [])
    if not isinstance(obs, list):
        raise BroadcastError("obstacles: must be a list")
    for i, o in enumerate(obs):
        where = f"obstacles[{i}]"
        if not isinstance(o, dict):
            raise BroadcastError(f"{where}: must be an object")
        oid = str(o.get("id", f"obstacle-{i}"))
        size = _vec(o.get("size"), f"{where}.size")
        if any(s <= 0 for s in size):
            raise BroadcastError(f"{where}.size: every length must be > 0, got {list(size)}")
        out.obstacles[oid] = Box(_vec(o.get("min"), f"{where}.min"), size)
    rm = doc.get("remove", [])
    if not isinstance(rm, list):
        raise BroadcastError("remove: must be a list of obstacle ids")
    out.remove = [str(r) for r in rm]
    counts = doc.get("uav_counts", {})
    if not isinstance(counts, dict):
        raise BroadcastError("uav_counts: must be an object {\"cell\": count}")
    for k, v in counts.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise BroadcastError(f"uav_counts[{k!r}]: must be a non-negative integer, got {v!r}")
        out.uav_counts[str(k)] = v
    traffic = doc.get("traffic", [])
    if not isinstance(traffic, list):
        raise BroadcastError("traffic: must be a list")
    out.traffic = [_traffic(t, f"traffic[{i}]") for i, t in enumerate(traffic)]
    return out


def encode_broadcast(obstacles: dict[str, Box] | None = None,
                     uav_counts: dict[str, int] | None = None,
                     remove: list[str] | None = None,
                     traffic: list[RelayedTraffic] | None = None) -> bytes:
    """The datagram a ground station sends (keep traffic to a few hundred aircraft a
    datagram: MAX_DATAGRAM bytes is the limit)."""
    doc: dict[str, object] = {}
    if obstacles:
        doc["obstacles"] = [{"id": k, "min": list(b.min_m), "size": list(b.size_m)}
                            for k, b in obstacles.items()]
    if uav_counts:
        doc["uav_counts"] = {str(k): int(v) for k, v in uav_counts.items()}
    if remove:
        doc["remove"] = list(remove)
    if traffic:
        doc["traffic"] = [{"icao": f"{t.icao:06X}", "lat_deg": round(t.lat_deg, 7),
                           "lon_deg": round(t.lon_deg, 7), "alt_m": round(t.alt_m, 2),
                           "gs_m_s": t.gs_m_s, "track_deg": t.track_deg, "vr_m_s": t.vr_m_s,
                           "age_s": round(t.age_s, 3), "category": t.category}
                          for t in traffic]
    return json.dumps(doc).encode("utf-8")


def parse_listen(spec: str) -> tuple[str, int]:
    """"udp:HOST:PORT" -> (host, port)."""
    kind, host, port = spec.split(":")
    if kind != "udp":
        raise ValueError(f"broadcast.listen: expected udp:HOST:PORT, got {spec!r}")
    return host, int(port)


class BroadcastReceiver:
    """A non-blocking UDP socket; poll() returns the datagrams parsed since the last call."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.bad = 0

    @property
    def port(self) -> int:
        """The bound port (useful when 0 was asked)."""
        return self.sock.getsockname()[1]

    def poll(self) -> list[Broadcast]:
        """Every datagram waiting now; malformed ones are logged, counted and skipped."""
        out: list[Broadcast] = []
        while True:
            try:
                data, peer = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError as e:
                log.warning("broadcast socket: %s", e)
                return out
            try:
                out.append(parse_broadcast(data))
            except BroadcastError as e:
                self.bad += 1
                log.warning("broadcast from %s:%d rejected: %s", peer[0], peer[1], e)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


def send_broadcast(host: str, port: int, payload: bytes) -> None:
    """Send one datagram (what a ground station does; the demo and tests use it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(payload, (host, port))
