"""Plain data types that pass between ADS-B OUT, ADS-B IN, the planner bridge and MAVLink."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class OwnState:
    """One own-ship state to encode; a None field means that frame kind is not made."""

    icao: int
    t_s: float = 0.0
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_ft: float | None = None
    gs_kt: float | None = None
    track_deg: float | None = None
    vr_fpm: float | None = None
    callsign: str | None = None
    on_ground: bool = False
    category: int = 0  # emitter category within the TC of the identification frame
    squawk: int | None = None  # the 4 octal digits written as a decimal int, e.g. 7700
    alt_geom_ft: float | None = None
    # Airspeed velocity (TC 19 subtypes 3/4), used when gs_kt is None.
    tas_kt: float | None = None
    ias_kt: float | None = None
    heading_deg: float | None = None
    emergency: int | None = None  # TC 28 emergency state 0..6; None: derived from squawk


UAV_EMITTER = ("B", 6)  # DO-260B emitter category B6: unmanned aerial vehicle
# The same as a traffic table keeps it (readsb's byte, whose hex is the name: 0xB6 is "B6").
UAV_CATEGORY = int(f"{UAV_EMITTER[0]}{UAV_EMITTER[1]}", 16)


@dataclass(frozen=True)
class Frame:
    """One received (or scheduled) Mode S frame."""

    data: bytes  # 7 or 14 bytes, after any repair
    timestamp_12mhz: int = 0  # Beast 12 MHz counter, from the sample index
    t_s: float = 0.0  # seconds since the start of the stream (or wall clock for live sources)
    rssi_dbfs: float = 0.0
    corrected_bits: int = 0

    @property
    def hex(self) -> str:
        """Upper-case hex of the frame bytes."""
        return self.data.hex().upper()


@dataclass
class Aircraft:
    """One traffic-table entry, keyed by ICAO address; None means not yet known."""

    icao: int
    callsign: str | None = None
    category: int | None = None  # readsb style: 0xA0..0xD7 (set A-D << 4 | category)
    squawk: int | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_baro_ft: float | None = None
    alt_geom_ft: float | None = None
    gs_kt: float | None = None
    track_deg: float | None = None
    vr_fpm: float | None = None
    on_ground: bool = False
    last_seen_s: float = 0.0
    last_pos_s: float | None = None
    messages: int = 0
    rssi_dbfs: float | None = None
    flags: list[str] = field(default_factory=list)  # plausibility notes, e.g. "jump 1500 kt"
    # Added by the traffic table (adsb/decode/track.py):
    first_seen_s: float = 0.0
    vr_source: str | None = None  # "baro" or "gnss": which rate vr_fpm is
    heading_deg: float | None = None  # from airspeed-type velocity (TC 19 subtype 3/4)
    ias_kt: float | None = None
    tas_kt: float | None = None
    pos_method: str | None = None  # how the last position was found: "pair", "local", ...
    addr_type: str | None = None  # readsb's address type: "adsb_icao", "tisb_other", "mode_s", ...
    positions: int = 0  # accepted positions
    rejected_positions: int = 0  # positions the plausibility check kept out of the track
    history: list[tuple[float, float, float, float | None]] = field(
        default_factory=list
    )  # accepted (t_s, lat_deg, lon_deg, alt_ft), newest last, bounded by the table
