"""The bridge's TOML configuration: read with tomllib, validated up front, errors name the field."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

from adsb.iq_formats import FORMATS
from adsb.limits import (
    MAX_PPM,
    MAX_RATE_HZ,
    MAX_RETRY_S,
    MIN_RATE_HZ,
    RTLSDR_MAX_DEVICE,
    RTLSDR_MAX_RATE_HZ,
)
from mavlink_bridge.limits import MAX_BAUD, MAX_TIMEOUT_S, MIN_BAUD
from planner.limits import MAX_CELLS, MAX_COORD_M
from rpi.limits import MAX_STATUS_INTERVAL_S
from rpi.view import TrafficPolicy  # [traffic] is the view's policy, not a copy of it

SOURCES = ("rtlsdr", "file", "beast", "avr")
# Where own-ship ADS-B OUT frames go. Only "iq-file"/"avr-file"/"none" stay off the air; the
# others hand frames to another program, which needs an authorisation to transmit on 1090 MHz.
SINKS = ("iq-file", "avr-file", "tcp-avr", "tcp-beast", "stdout", "none")
MISSION_FRAMES = ("relative", "global")
MISSION_ENDS = ("land", "rtl")
UPDATE_CHECKS = ("flying", "holding")  # mission.check_updates: when an update is read back
# readsb's standard ports: a network source's default, and our outputs'.
READSB_PORTS = {"avr": 30002, "sbs": 30003, "beast": 30005}


MAX_WORKERS = 256  # radio.workers: decoding threads


class ConfigError(ValueError):
    """One or more invalid settings; each message names its field, e.g. `radio.gain_db`."""

    def __init__(self, errors: list[str]) -> None:
        self.errors = list(errors)
        super().__init__("invalid configuration:\n  " + "\n  ".join(self.errors))


@dataclass(frozen=True)
class AirspaceConfig:
    """The planner's airspace: its WGS84 origin (ENU corner) and its grid."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float = 0.0
    size_m: tuple[float, float, float] = (1000.0, 1000.0, 250.0)
    cells: tuple[int, int, int] = (5, 5, 5)


@dataclass(frozen=True)
class ObstaclesConfig:
    """Static obstacles: our JSON ({"static_obstacles": [...]}) or GeoJSON footprints."""

    file: Path | None = None
    default_height_m: float = 10.0  # GeoJSON features that carry no height


@dataclass(frozen=True)
class RadioConfig:
    """ADS-B IN source settings."""

    source: str = "rtlsdr"
    device: int = 0
    gain_db: float | None = None  # None: the tuner's AGC
    ppm: int = 0
    rate_hz: float = 2_400_000.0
    file: Path | None = None
    format: str = "cu8"
    realtime: bool = False  # pace file replay at the sample rate, as a live dongle would
    host: str = "127.0.0.1"
    port: int = READSB_PORTS["beast"]
    retry_s: float = 5.0  # reconnect / re-open delay after the dongle or feed goes away
    workers: int | None = None  # I/Q decoding threads; None: every core the process may use


@dataclass(frozen=True)
class MavlinkConfig:
    """The autopilot link."""

    connection: str = "serial:/dev/serial0:921600"
    baud: int = 921600
    mission_frame: str = "relative"
    forward_adsb: bool = True
    forward_radius_m: float = 0.0  # only traffic this near the vehicle (0: all)
    timeout_s: float = 5.0  # no heartbeat for this long: the link is down


@dataclass(frozen=True)
class OutputsConfig:
    """The standard ADS-B IN network outputs (readsb's ports); 0 turns one off."""

    bind: str = "127.0.0.1"
    avr_port: int = READSB_PORTS["avr"]
    beast_port: int = READSB_PORTS["beast"]
    sbs_port: int = READSB_PORTS["sbs"]
    json_port: int = 8080  # aircraft.json over HTTP
    json_file: Path | None = None  # also written here, as readsb does for tar1090
    map: bool = True  # the live map page at / on json_port (rpi.web)
    tile_url: str | None = None  # a WGS84 basemap under the map, e.g. a local tile server


@dataclass(frozen=True)
class OwnshipConfig:
    """Own-ship ADS-B OUT: identity and where the frames go (default: a file, off the air)."""

    icao: int = 0
    callsign: str = ""
    sink: str = "avr-file"
    path: Path | None = Path("ownship.avr")
    format: str = "cu8"
    rate_hz: float = 2_000_000.0
    host: str = "127.0.0.1"
    port: int = 30012
    df: int = 18  # DF18 CF=0: a non-transponder device, which a UAV is
    emitter: str = "B6"  # DO-260B emitter category (set A-D, code 0-7): B6 is a UAV
    latency_s: float = 1.0  # stdout I/Q: frames go out this long after their scheduled time


@dataclass(frozen=True)
class MissionConfig:
    """The flight to plan: local ENU start and goal, and how the mission ends."""

    start_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_m: tuple[float, float, float] = (750.0, 900.0, 80.0)
    end: str = "land"
    autostart: bool = False  # arm, set AUTO and start once the mission is up
    plan_after_s: float = 10.0  # listen this long before the first plan (fast file: its end)
    replan_min_interval_s: float = 2.0  # traffic moves every second; do not chase each update
    window: bool = True  # SSP's sliding window on each cell entry; false: the take-off route
    # An in-flight update is read back "flying" (once the vehicle resumed; a difference holds
    # it and sends the mission again, read back that time while it holds) or "holding" (before
    # it resumes: the hold for each update is about twice as long).
    check_updates: str = "flying"


@dataclass(frozen=True)
class BroadcastConfig:
    """The ground station's broadcast of sudden obstacles and UAV counts (JSON over UDP)."""

    listen: str | None = None  # e.g. "udp:127.0.0.1:14600"; None: no broadcast input


@dataclass(frozen=True)
class StatusConfig:
    """The health line."""

    interval_s: float = 1.0


@dataclass(frozen=True)
class BridgeConfig:
    """The whole service configuration."""

    airspace: AirspaceConfig
    obstacles: ObstaclesConfig = field(default_factory=ObstaclesConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    outputs: OutputsConfig = field(default_factory=OutputsConfig)
    ownship: OwnshipConfig = field(default_factory=OwnshipConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    traffic: TrafficPolicy = field(default_factory=TrafficPolicy)
    broadcast: BroadcastConfig = field(default_factory=BroadcastConfig)
    status: StatusConfig = field(default_factory=StatusConfig)
    planner: dict[str, Any] = field(default_factory=dict)  # PlannerParams overrides
    seed: int = 1


class _Reader:
    """Pulls typed values out of one TOML table, collecting every error with its field path."""

    def __init__(self, table: Any, prefix: str, errors: list[str], base: Path) -> None:
        self.prefix = prefix
        self.errors = errors
        self.base = base
        if not isinstance(table, dict):
            errors.append(f"{prefix}: must be a table")
            table = {}
        self.table = dict(table)
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        if not key.isprintable() or len(key) > 40:
            key = repr(key[:40])  # the message stays one line
        return f"{self.prefix}.{key}" if self.prefix else key

    def raw(self, key: str) -> Any:
        """The value of `key` as TOML gave it (None when absent), marked as read."""
        self.used.add(key)
        return self.table.get(key)

    def number(self, key: str, default: float, lo: float | None = None,
               hi: float | None = None, required: bool = False,
               positive: bool = False) -> float:
        """A finite int or float within [lo, hi]."""
        v = self.raw(key)
        if v is None:
            if required:
                self.errors.append(f"{self._name(key)}: required")
            return default
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.errors.append(f"{self._name(key)}: must be a finite number, got {v!r}")
            return default
        if (lo is not None and v < lo) or (hi is not None and v > hi) or (positive and v <= 0):
            rng = "> 0" if positive else f"within [{lo}, {hi}]"
            self.errors.append(f"{self._name(key)}: must be {rng}, got {v!r}")
            return default
        return float(v)

    def integer(self, key: str, default: int, lo: int, hi: int) -> int:
        """An int within [lo, hi]."""
        v = self.raw(key)
        if v is None:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            self.errors.append(f"{self._name(key)}: must be an integer, got {v!r}")
            return default
        if not lo <= v <= hi:
            self.errors.append(f"{self._name(key)}: must be within [{lo}, {hi}], got {v}")
            return default
        return v

    def port(self, key: str, default: int) -> int:
        """A TCP/UDP port, 0 meaning off."""
        return self.integer(key, default, 0, 65535)

    def boolean(self, key: str, default: bool) -> bool:
        """true or false."""
        v = self.raw(key)
        if v is None:
            return default
        if not isinstance(v, bool):
            self.errors.append(f"{self._name(key)}: must be true or false, got {v!r}")
            return default
        return v

    @overload
    def string(self, key: str, default: str, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str: ...

    @overload
    def string(self, key: str, default: None, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None: ...

    def string(self, key: str, default: str | None, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None:
        """A string, optionally one of `choices`."""
        v = self.raw(key)
        if v is None:
            if required:
                self.errors.append(f"{self._name(key)}: required")
            return default
        if not isinstance(v, str):
            self.errors.append(f"{self._name(key)}: must be a string, got {v!r}")
            return default
        if choices is not None and v not in choices:
            self.errors.append(
                f"{self._name(key)}: must be one of {', '.join(choices)}, got {v!r}")
            return default
        return v

    def path(self, key: str, default: Path | None, must_exist: bool = False) -> Path | None:
        """A path, relative ones taken from the config file's folder."""
        v = self.string(key, None)
        if v is None:
            return default
        if not v:
            self.errors.append(f"{self._name(key)}: must not be empty")
            return default
        p = Path(v).expanduser()
        if not p.is_absolute():
            p = self.base / p
        if must_exist and not p.is_file():
            self.errors.append(f"{self._name(key)}: no such file: {p}")
        return p

    def vector(self, key: str, default: tuple, n: int = 3, integer: bool = False,
               positive: bool = False) -> tuple:
        """A list of n numbers."""
        v = self.raw(key)
        if v is None:
            return default
        kind = int if integer else int | float
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(a, kind) and not isinstance(a, bool) for a in v)
                or not all(math.isfinite(a) for a in v)):
            what = "integers" if integer else "finite numbers"
            self.errors.append(f"{self._name(key)}: must be a list of {n} {what}, got {v!r}")
            return default
        if positive and any(a <= 0 for a in v):
            self.errors.append(f"{self._name(key)}: every entry must be > 0, got {v!r}")
            return default
        return tuple(int(a) if integer else float(a) for a in v)

    def sub(self, key: str) -> _Reader:
        """The reader of a nested table (absent: empty)."""
        v = self.raw(key)
        return _Reader({} if v is None else v, self._name(key), self.errors, self.base)

    def finish(self) -> None:
        """Report keys that nothing read: a typo must not silently fall back to a default."""
        for k in sorted(set(self.table) - self.used):
            self.errors.append(f"{self._name(k)}: unknown setting")


_ICAO_RE = re.compile(r"^[0-9A-Fa-f]{6}$")
_CALLSIGN_RE = re.compile(r"^[A-Z0-9 ]{0,8}$")
_CONN_RE = re.compile(r"^(serial:|udpin:|udpout:|udp:|tcp:|tcpin:|/dev/|COM\d)")


def _connection_problem(conn: str) -> str | None:
    """What the link would refuse at start (its own parser), or a serial baud out of range."""
    from mavlink_bridge.link import parse_connection

    try:
        ep = parse_connection(conn)
    except ValueError as e:
        return str(e)
    if ep.kind == "serial" and not MIN_BAUD <= ep.baud <= MAX_BAUD:
        return f"baud rate {ep.baud} is outside [{MIN_BAUD}, {MAX_BAUD}]"
    return None


def parse_config(doc: dict[str, Any], base: Path | None = None) -> BridgeConfig:
    """Validate a parsed TOML document; raise ConfigError listing every bad field."""
    errors: list[str] = []
    base = base or Path.cwd()
    top = _Reader(doc, "", errors, base)

    a = top.sub("airspace")
    airspace = AirspaceConfig(
        origin_lat_deg=a.number("origin_lat_deg", 0.0, -90, 90, required=True),
        origin_lon_deg=a.number("origin_lon_deg", 0.0, -180, 180, required=True),
        origin_alt_m=a.number("origin_alt_m", AirspaceConfig.origin_alt_m, -500, 9000),
        size_m=a.vector("size_m", AirspaceConfig.size_m, positive=True),
        cells=a.vector("cells", AirspaceConfig.cells, integer=True, positive=True),
    )
    n_cells = math.prod(airspace.cells)
    if n_cells > MAX_CELLS:
        errors.append(f"airspace.cells: {' x '.join(map(str, airspace.cells))} = {n_cells} "
                      f"cells, more than the limit of {MAX_CELLS}")
    if any(not 0 < v <= MAX_COORD_M for v in airspace.size_m):
        errors.append(f"airspace.size_m: every entry must be within (0, {MAX_COORD_M:g}] m, "
                      f"got {list(airspace.size_m)}")
    a.finish()

    o = top.sub("obstacles")
    obstacles = ObstaclesConfig(
        file=o.path("file", ObstaclesConfig.file, must_exist=True),
        default_height_m=o.number("default_height_m", ObstaclesConfig.default_height_m,
                                  positive=True),
    )
    o.finish()

    r = top.sub("radio")
    source = r.string("source", RadioConfig.source, SOURCES)
    gain = r.raw("gain_db")
    if gain == "auto" or gain is None:
        gain_db = None
    elif isinstance(gain, int | float) and not isinstance(gain, bool) and 0 <= gain <= 60:
        gain_db = float(gain)
    else:
        errors.append(f"radio.gain_db: must be \"auto\" or a number of dB in [0, 60], got {gain!r}")
        gain_db = None
    # An RTL-SDR tops out at 3.2 Msps; a recording may be faster (a HackRF, an Airspy).
    max_rate = RTLSDR_MAX_RATE_HZ if source == "rtlsdr" else MAX_RATE_HZ
    radio = RadioConfig(
        source=source,
        device=r.integer("device", RadioConfig.device, 0, RTLSDR_MAX_DEVICE),
        gain_db=gain_db,
        ppm=r.integer("ppm", RadioConfig.ppm, -MAX_PPM, MAX_PPM),
        rate_hz=r.number("rate_hz", RadioConfig.rate_hz, MIN_RATE_HZ, max_rate),
        file=r.path("file", RadioConfig.file, must_exist=source == "file"),
        format=r.string("format", RadioConfig.format, FORMATS),
        realtime=r.boolean("realtime", RadioConfig.realtime),
        host=r.string("host", RadioConfig.host),
        port=r.port("port", READSB_PORTS.get(source, RadioConfig.port)),
        retry_s=r.number("retry_s", RadioConfig.retry_s, 0.0, MAX_RETRY_S, positive=True),
        workers=r.integer("workers", 0, 1, MAX_WORKERS) or None,
    )
    if source == "file" and radio.file is None:
        errors.append("radio.file: required when radio.source is \"file\"")
    if source in ("beast", "avr") and radio.port == 0:
        errors.append("radio.port: must be a port number for a network source")
    r.finish()

    m = top.sub("mavlink")
    conn = m.string("connection", MavlinkConfig.connection)
    if conn is not None and not _CONN_RE.match(conn):
        errors.append(
            "mavlink.connection: expected a pymavlink connection string such as "
            f"serial:/dev/serial0:921600, udpin:0.0.0.0:14550 or tcp:127.0.0.1:5760, got {conn!r}")
    elif conn is not None:
        problem = _connection_problem(conn)
        if problem:
            errors.append(f"mavlink.connection: {problem}")
    mavlink = MavlinkConfig(
        connection=conn,
        baud=m.integer("baud", MavlinkConfig.baud, MIN_BAUD, MAX_BAUD),
        mission_frame=m.string("mission_frame", MavlinkConfig.mission_frame, MISSION_FRAMES),
        forward_adsb=m.boolean("forward_adsb", MavlinkConfig.forward_adsb),
        forward_radius_m=m.number("forward_radius_m", MavlinkConfig.forward_radius_m, 0,
                                  1_000_000),
        timeout_s=m.number("timeout_s", MavlinkConfig.timeout_s, 0.0, MAX_TIMEOUT_S,
                           positive=True),
    )
    m.finish()

    out = top.sub("outputs")
    outputs = OutputsConfig(
        bind=out.string("bind", OutputsConfig.bind),
        avr_port=out.port("avr_port", OutputsConfig.avr_port),
        beast_port=out.port("beast_port", OutputsConfig.beast_port),
        sbs_port=out.port("sbs_port", OutputsConfig.sbs_port),
        json_port=out.port("json_port", OutputsConfig.json_port),
        json_file=out.path("json_file", OutputsConfig.json_file),
        map=out.boolean("map", OutputsConfig.map),
        tile_url=out.string("tile_url", OutputsConfig.tile_url),
    )
    if outputs.tile_url is not None and not (
            outputs.tile_url.startswith(("http://", "https://"))
            and all(k in outputs.tile_url for k in ("{z}", "{x}", "{y}"))):
        errors.append(f"outputs.tile_url: must be an http(s) URL with {{z}}, {{x}} and {{y}}, "
                      f"got {outputs.tile_url!r}")
    ports = [(k, getattr(outputs, k)) for k in ("avr_port", "beast_port", "sbs_port", "json_port")]
    seen: dict[int, str] = {}
    for k, p in ports:
        if p and p in seen:
            errors.append(f"outputs.{k}: port {p} is already used by outputs.{seen[p]}")
        seen.setdefault(p, k)
    out.finish()

    s = top.sub("ownship")
    icao_s = s.string("icao", None, required=True)
    icao = 0
    if icao_s is not None:
        if _ICAO_RE.match(icao_s) and int(icao_s, 16) != 0:
            icao = int(icao_s, 16)
        else:
            errors.append(f"ownship.icao: must be 6 hex digits (a 24-bit address), got {icao_s!r}")
    callsign = s.string("callsign", OwnshipConfig.callsign)
    if not _CALLSIGN_RE.match(callsign):
        errors.append("ownship.callsign: at most 8 characters from A-Z, 0-9 and space, "
                      f"got {callsign!r}")
    sink = s.string("sink", OwnshipConfig.sink, SINKS)
    ownship = OwnshipConfig(
        icao=icao,
        callsign=callsign,
        sink=sink,
        path=s.path("path", OwnshipConfig.path if sink == "avr-file" else None),
        format=s.string("format", OwnshipConfig.format, FORMATS),
        rate_hz=s.number("rate_hz", OwnshipConfig.rate_hz, MIN_RATE_HZ, MAX_RATE_HZ),
        host=s.string("host", OwnshipConfig.host),
        port=s.port("port", OwnshipConfig.port),
        df=s.integer("df", OwnshipConfig.df, 17, 18),
        emitter=s.string("emitter", OwnshipConfig.emitter),
        latency_s=s.number("latency_s", OwnshipConfig.latency_s, 0.05, 10.0),
    )
    if not re.match(r"^[A-D][0-7]$", ownship.emitter):
        errors.append("ownship.emitter: a DO-260B emitter category, set A-D and code 0-7 "
                      f"(B6 is a UAV), got {ownship.emitter!r}")
    if sink in ("iq-file", "avr-file") and ownship.path is None:
        errors.append(f"ownship.path: required when ownship.sink is \"{sink}\"")
    if sink in ("tcp-avr", "tcp-beast") and ownship.port == 0:
        errors.append(f"ownship.port: must be a port number for sink \"{sink}\"")
    s.finish()

    mi = top.sub("mission")
    mission = MissionConfig(
        start_m=mi.vector("start_m", MissionConfig.start_m),
        goal_m=mi.vector("goal_m", MissionConfig.goal_m),
        end=mi.string("end", MissionConfig.end, MISSION_ENDS),
        autostart=mi.boolean("autostart", MissionConfig.autostart),
        plan_after_s=mi.number("plan_after_s", MissionConfig.plan_after_s, 0, 3600),
        replan_min_interval_s=mi.number("replan_min_interval_s",
                                        MissionConfig.replan_min_interval_s, 0, 3600),
        window=mi.boolean("window", MissionConfig.window),
        check_updates=mi.string("check_updates", MissionConfig.check_updates, UPDATE_CHECKS),
    )
    for name in ("start_m", "goal_m"):
        p = getattr(mission, name)
        if not all(0 <= c <= hi for c, hi in zip(p, airspace.size_m, strict=True)):
            errors.append(f"mission.{name}: {list(p)} is outside the airspace "
                          f"[0, {list(airspace.size_m)}]")
    mi.finish()

    t = top.sub("traffic")
    traffic = TrafficPolicy(
        lookahead_s=t.number("lookahead_s", TrafficPolicy.lookahead_s, 0, 600),
        margin_h_m=t.number("margin_h_m", TrafficPolicy.margin_h_m, 0, 10_000),
        margin_v_m=t.number("margin_v_m", TrafficPolicy.margin_v_m, 0, 10_000),
        near_m=t.number("near_m", TrafficPolicy.near_m, 0, 1_000_000),
        stale_s=t.number("stale_s", TrafficPolicy.stale_s, positive=True),
        uav_obstacles=t.boolean("uav_obstacles", TrafficPolicy.uav_obstacles),
    )
    t.finish()

    b = top.sub("broadcast")
    listen = b.string("listen", BroadcastConfig.listen)
    if listen is not None and not re.match(r"^udp:[^:]+:\d+$", listen):
        errors.append(f"broadcast.listen: expected udp:HOST:PORT, got {listen!r}")
    elif listen is not None and not 1 <= int(listen.rsplit(":", 1)[1]) <= 65535:
        errors.append(f"broadcast.listen: port must be within [1, 65535], got {listen!r}")
    broadcast = BroadcastConfig(listen=listen)
    b.finish()

    st = top.sub("status")
    status = StatusConfig(interval_s=st.number("interval_s", StatusConfig.interval_s, 0.0,
                                               MAX_STATUS_INTERVAL_S, positive=True))
    st.finish()

    planner_tab = top.raw("planner")
    planner = _planner_overrides({} if planner_tab is None else planner_tab, errors)
    seed = top.integer("seed", BridgeConfig.seed, 0, 2**63 - 1)
    top.finish()

    if errors:
        raise ConfigError(errors)
    return BridgeConfig(airspace=airspace, obstacles=obstacles, radio=radio, mavlink=mavlink,
                        outputs=outputs, ownship=ownship, mission=mission, traffic=traffic,
                        broadcast=broadcast, status=status, planner=planner, seed=seed)


def _planner_overrides(tab: Any, errors: list[str]) -> dict[str, Any]:
    """Check [planner] against planner.params.PlannerParams (its own validation, renamed)."""
    if not isinstance(tab, dict):
        errors.append("planner: must be a table")
        return {}
    from planner.params import PlannerParams

    try:
        PlannerParams.from_dict(tab)
    except ValueError as e:
        # The planner names fields "params.x"; here they live in the [planner] table.
        errors.append(re.sub(r"^params\b", "planner", str(e)))
        return {}
    return dict(tab)


def load_config(path: str | Path) -> BridgeConfig:
    """Read and validate a TOML config file; raise ConfigError naming every bad field."""
    from rpi.limits import MAX_CONFIG_BYTES

    p = Path(path)
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)  # /dev/zero must not fill the memory
    except OSError as e:
        raise ConfigError([f"{p}: cannot read: {e.strerror or e}"]) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError([f"{p}: larger than the limit of {MAX_CONFIG_BYTES // 1024} KiB "
                           "for a configuration"])
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError([f"{p}: not UTF-8 text"]) from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError([f"{p}: TOML syntax error: {e}"]) from None
    return parse_config(doc, base=p.resolve().parent)
