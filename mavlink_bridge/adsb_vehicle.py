"""Traffic table -> ADSB_VEHICLE (#246) for the autopilot, at >= 1 Hz per aircraft.

ArduPilot (AP_ADSB::handle_adsb_vehicle) takes these only with ADSB_TYPE=1; it drops an
aircraft with zero lat/lon, without the VALID_COORDS/VALID_ALTITUDE flags, with tslc > 5 s,
outside ADSB_LIST_RADIUS (m) or ADSB_LIST_ALT, or with its own ICAO (ADSB_ICAO_ID).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.dialects.v20.ardupilotmega import (
    ADSB_ALTITUDE_TYPE_GEOMETRIC,
    ADSB_ALTITUDE_TYPE_PRESSURE_QNH,
    ADSB_FLAGS_BARO_VALID,
    ADSB_FLAGS_VALID_ALTITUDE,
    ADSB_FLAGS_VALID_CALLSIGN,
    ADSB_FLAGS_VALID_COORDS,
    ADSB_FLAGS_VALID_HEADING,
    ADSB_FLAGS_VALID_SQUAWK,
    ADSB_FLAGS_VALID_VELOCITY,
    ADSB_FLAGS_VERTICAL_VELOCITY_VALID,
)

from adsb.types import UAV_CATEGORY, Aircraft
from adsb.units import M_PER_FT, MPS_PER_FPM, MPS_PER_KT
from mavlink_bridge.geo import ground_distance_m

if TYPE_CHECKING:
    from mavlink_bridge.link import MavLink

STALE_S = 5.0  # ArduPilot's VEHICLE_TIMEOUT_MS: older traffic is dropped

# DO-260B emitter category (set A..D, code 0..7, readsb's 0xA0..0xD7) -> ADSB_EMITTER_TYPE.
_EMITTER = {
    0xA1: mav2.ADSB_EMITTER_TYPE_LIGHT,
    0xA2: mav2.ADSB_EMITTER_TYPE_SMALL,
    0xA3: mav2.ADSB_EMITTER_TYPE_LARGE,
    0xA4: mav2.ADSB_EMITTER_TYPE_HIGH_VORTEX_LARGE,
    0xA5: mav2.ADSB_EMITTER_TYPE_HEAVY,
    0xA6: mav2.ADSB_EMITTER_TYPE_HIGHLY_MANUV,
    0xA7: mav2.ADSB_EMITTER_TYPE_ROTOCRAFT,
    0xB1: mav2.ADSB_EMITTER_TYPE_GLIDER,
    0xB2: mav2.ADSB_EMITTER_TYPE_LIGHTER_AIR,
    0xB3: mav2.ADSB_EMITTER_TYPE_PARACHUTE,
    0xB4: mav2.ADSB_EMITTER_TYPE_ULTRA_LIGHT,
    UAV_CATEGORY: mav2.ADSB_EMITTER_TYPE_UAV,  # 0xB6
    0xB7: mav2.ADSB_EMITTER_TYPE_SPACE,
    0xC1: mav2.ADSB_EMITTER_TYPE_EMERGENCY_SURFACE,
    0xC2: mav2.ADSB_EMITTER_TYPE_SERVICE_SURFACE,
    0xC3: mav2.ADSB_EMITTER_TYPE_POINT_OBSTACLE,  # C3..C5 (point, cluster, line): a point
    0xC4: mav2.ADSB_EMITTER_TYPE_POINT_OBSTACLE,
    0xC5: mav2.ADSB_EMITTER_TYPE_POINT_OBSTACLE,
}


def emitter_type(category: int | None) -> int:
    """ADSB_EMITTER_TYPE for a readsb-style category (0xA0..0xD7); 0 (NO_INFO) if unknown."""
    if category is None:
        return mav2.ADSB_EMITTER_TYPE_NO_INFO
    return _EMITTER.get(int(category), mav2.ADSB_EMITTER_TYPE_NO_INFO)


def squawk_valid(squawk: int | None) -> bool:
    """True for a 4-digit octal Mode A code written as decimal digits (e.g. 7700)."""
    return squawk is not None and 0 <= squawk <= 7777 and all(c in "01234567" for c in
                                                               f"{squawk:04d}")


@dataclass(frozen=True)
class AdsbVehicleFields:
    """The ADSB_VEHICLE fields for one aircraft, in wire units."""

    ICAO_address: int
    lat: int
    lon: int
    altitude_type: int
    altitude: int
    heading: int
    hor_velocity: int
    ver_velocity: int
    callsign: bytes
    emitter_type: int
    tslc: int
    flags: int
    squawk: int

    def to_message(self, mav: ModuleType) -> Any:
        """Build the pymavlink ADSB_VEHICLE message."""
        return mav.MAVLink_adsb_vehicle_message(
            self.ICAO_address, self.lat, self.lon, self.altitude_type, self.altitude,
            self.heading, self.hor_velocity, self.ver_velocity, self.callsign,
            self.emitter_type, self.tslc, self.flags, self.squawk,
        )


def _clip(v: float, lo: int, hi: int) -> int:
    return int(min(max(round(v), lo), hi))


def adsb_vehicle_fields(ac: Aircraft, now_s: float) -> AdsbVehicleFields | None:
    """Map one traffic-table entry to ADSB_VEHICLE fields; None if it has no usable position.

    Altitude: geometric when known (ArduPilot compares ADS-B altitude with its own AMSL
    altitude), else barometric with altitude_type pressure.
    """
    if ac.lat_deg is None or ac.lon_deg is None:
        return None
    if not (math.isfinite(ac.lat_deg) and math.isfinite(ac.lon_deg)):
        return None
    if abs(ac.lat_deg) > 90 or abs(ac.lon_deg) > 180 or not 0 < ac.icao <= 0xFFFFFF:
        return None
    flags = ADSB_FLAGS_VALID_COORDS
    alt_type, alt_mm = ADSB_ALTITUDE_TYPE_PRESSURE_QNH, 0.0
    if ac.alt_geom_ft is not None and math.isfinite(ac.alt_geom_ft):
        alt_type, alt_mm = ADSB_ALTITUDE_TYPE_GEOMETRIC, ac.alt_geom_ft * M_PER_FT * 1000.0
        flags |= ADSB_FLAGS_VALID_ALTITUDE
    elif ac.alt_baro_ft is not None and math.isfinite(ac.alt_baro_ft):
        alt_mm = ac.alt_baro_ft * M_PER_FT * 1000.0
        flags |= ADSB_FLAGS_VALID_ALTITUDE
    if ac.alt_baro_ft is not None and math.isfinite(ac.alt_baro_ft):
        flags |= ADSB_FLAGS_BARO_VALID
    heading = 0
    if ac.track_deg is not None and math.isfinite(ac.track_deg):
        heading = round((ac.track_deg % 360.0) * 100.0) % 36000
        flags |= ADSB_FLAGS_VALID_HEADING
    hor = 0
    if ac.gs_kt is not None and math.isfinite(ac.gs_kt):
        hor = _clip(ac.gs_kt * MPS_PER_KT * 100.0, 0, 65535)
        flags |= ADSB_FLAGS_VALID_VELOCITY
    ver = 0
    if ac.vr_fpm is not None and math.isfinite(ac.vr_fpm):
        ver = _clip(ac.vr_fpm * MPS_PER_FPM * 100.0, -32768, 32767)
        flags |= ADSB_FLAGS_VERTICAL_VELOCITY_VALID
    callsign = b""
    if ac.callsign:
        cs = ac.callsign.strip().upper()[:8]
        if cs:
            callsign = cs.ljust(8).encode("ascii", "replace")
            flags |= ADSB_FLAGS_VALID_CALLSIGN
    squawk = 0
    if ac.squawk is not None and squawk_valid(ac.squawk):
        squawk = int(ac.squawk)
        flags |= ADSB_FLAGS_VALID_SQUAWK
    return AdsbVehicleFields(
        ICAO_address=int(ac.icao),
        lat=_clip(ac.lat_deg * 1e7, -900000000, 900000000),
        lon=_clip(ac.lon_deg * 1e7, -1800000000, 1800000000),
        altitude_type=alt_type,
        altitude=_clip(alt_mm, -(2**31), 2**31 - 1),
        heading=heading,
        hor_velocity=hor,
        ver_velocity=ver,
        callsign=callsign,
        emitter_type=emitter_type(ac.category),
        tslc=_clip(max(0.0, now_s - ac.last_seen_s), 0, 255),
        flags=flags,
        squawk=squawk,
    )


def is_stale(ac: Aircraft, now_s: float, stale_s: float = STALE_S) -> bool:
    """True when the aircraft, or its position, is older than `stale_s`."""
    if now_s - ac.last_seen_s > stale_s:
        return True
    return ac.last_pos_s is not None and now_s - ac.last_pos_s > stale_s


class AdsbForwarder:
    """Sends ADSB_VEHICLE for each fresh aircraft at `rate_hz`, never for our own ICAO.

    An aircraft is due again `tick_margin_s` before 1/rate_hz has passed, so calling
    tick(aircraft, now_s) at least every `tick_margin_s` keeps every aircraft at >= rate_hz.
    With `radius_m`, only aircraft within that ground distance of `own_position` (lat, lon in
    degrees, when known) go out, as ADSB_LIST_RADIUS would keep them at the autopilot: on a
    busy sky that is what a 57600-baud telemetry radio has room for.
    """

    def __init__(self, link: MavLink | None, own_icao: int | None, *, rate_hz: float = 1.0,
                 stale_s: float = STALE_S, tick_margin_s: float = 0.2,
                 radius_m: float | None = None) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz={rate_hz!r}: must be positive")
        if radius_m is not None and not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m={radius_m!r}: must be a positive number of metres")
        self.radius_m = radius_m
        self.own_position: tuple[float, float] | None = None
        self.link = link
        self.own_icao = own_icao
        self.period_s = 1.0 / rate_hz
        self.resend_after_s = max(0.5 * self.period_s, self.period_s - tick_margin_s)
        self.stale_s = stale_s
        self._last_sent: dict[int, float] = {}
        self.sent = 0

    def due(self, aircraft: Iterable[Aircraft], now_s: float) -> list[AdsbVehicleFields]:
        """The ADSB_VEHICLE fields to send now (pure apart from the per-aircraft send times)."""
        out: list[AdsbVehicleFields] = []
        seen: set[int] = set()
        for ac in aircraft:
            seen.add(ac.icao)
            if ac.icao == self.own_icao or is_stale(ac, now_s, self.stale_s):
                continue
            if not self._near(ac):
                continue
            last = self._last_sent.get(ac.icao)
            if last is not None and now_s - last < self.resend_after_s:
                continue
            fields = adsb_vehicle_fields(ac, now_s)
            if fields is None:
                continue
            self._last_sent[ac.icao] = now_s
            out.append(fields)
        for icao in [k for k in self._last_sent if k not in seen]:
            del self._last_sent[icao]  # aircraft gone from the table: memory stays flat
        return out

    def _near(self, ac: Aircraft) -> bool:
        own = self.own_position
        if self.radius_m is None or own is None or ac.lat_deg is None or ac.lon_deg is None:
            return True
        return ground_distance_m(own[0], own[1], ac.lat_deg, ac.lon_deg) <= self.radius_m

    def tick(self, aircraft: Iterable[Aircraft], now_s: float, *, batch: int = 16) -> int:
        """Send what is due; return how many ADSB_VEHICLE messages went out.

        Sent in batches of `batch` per hold of the link's send lock, so mission and command
        messages interleave with a burst instead of waiting behind it on a slow serial link.
        """
        fields = self.due(aircraft, now_s)
        if not fields:
            return 0
        if self.link is None:
            raise RuntimeError("AdsbForwarder.tick needs a link (due() works without one)")
        link = self.link
        mav = link.mav
        for i in range(0, len(fields), batch):
            link.send_many([f.to_message(mav) for f in fields[i:i + batch]])
            self.sent += len(fields[i:i + batch])
        return len(fields)
