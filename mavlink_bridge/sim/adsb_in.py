"""ADS-B IN of the simulated vehicle: what ArduPilot's AP_ADSB does with ADSB_VEHICLE.

Nothing unless ADSB_TYPE is 1. Then, as AP_ADSB::handle_adsb_vehicle, a report is dropped
(and the aircraft removed if it was listed) when its lat/lon are both 0, it is outside
ADSB_LIST_RADIUS or ADSB_LIST_ALT (0 = no limit) of the vehicle, it carries our own ICAO
(ADSB_ICAO_ID), its address has more than 24 bits, it has neither VALID_COORDS nor
VALID_ALTITUDE (ArduPilot tests `flags & (COORDS | ALTITUDE)`, so either one passes), or its
tslc says it is over 5 s old. Entries then time out 5 s after their last update
(VEHICLE_TIMEOUT_MS), counted back from tslc.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20.ardupilotmega import ADSB_FLAGS_VALID_ALTITUDE, ADSB_FLAGS_VALID_COORDS

from mavlink_bridge.adsb_vehicle import STALE_S
from mavlink_bridge.geo import ground_distance_m
from mavlink_bridge.sim.params import Params

if TYPE_CHECKING:
    from pymavlink.dialects.v20.ardupilotmega import MAVLink_message



@dataclass(frozen=True)
class Traffic:
    """One ADSB_VEHICLE as the autopilot's traffic list holds it."""

    icao: int
    lat_deg: float
    lon_deg: float
    altitude_m: float
    altitude_type: int
    heading_deg: float
    hor_velocity_m_s: float
    ver_velocity_m_s: float
    callsign: str
    emitter_type: int
    squawk: int
    flags: int
    distance_m: float  # from the vehicle when received
    received_s: float  # on the caller's clock


class TrafficList:
    """The autopilot's list of ADS-B traffic, keyed by ICAO address."""

    def __init__(self, params: Params, timeout_s: float = STALE_S) -> None:
        self.params = params
        self.timeout_s = timeout_s
        self._entries: dict[int, Traffic] = {}
        self.dropped: Counter[str] = Counter()  # why reports were not kept
        self.heard: set[int] = set()  # every address ever kept (one int per aircraft)

    def consider(self, msg: MAVLink_message, own_lat_deg: float, own_lon_deg: float, now_s: float,
                 own_alt_m: float = 0.0) -> bool:
        """Take one ADSB_VEHICLE message; return True if it was kept."""
        m = msg
        if int(self.params.get("ADSB_TYPE")) != 1:
            self.dropped["ADSB_TYPE"] += 1  # AP_ADSB off: ArduPilot ignores them too
            return False
        icao = int(m.ICAO_address)
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        alt_m = m.altitude / 1000.0
        dist = ground_distance_m(own_lat_deg, own_lon_deg, lat, lon)
        radius = self.params.get("ADSB_LIST_RADIUS")
        list_alt = self.params.get("ADSB_LIST_ALT")
        own_icao = int(self.params.get("ADSB_ICAO_ID"))
        reason = None
        if m.lat == 0 and m.lon == 0:
            reason = "zero position"
        elif radius > 0 and dist > radius:
            reason = "outside ADSB_LIST_RADIUS"
        elif list_alt > 0 and abs(alt_m - own_alt_m) > list_alt:
            reason = "outside ADSB_LIST_ALT"
        elif own_icao != 0 and icao == own_icao:
            reason = "own ICAO"
        elif icao > 0xFFFFFF:
            reason = "address over 24 bits"
        elif not m.flags & (ADSB_FLAGS_VALID_COORDS | ADSB_FLAGS_VALID_ALTITUDE):
            reason = "no position flags"
        elif m.tslc > STALE_S:
            reason = "tslc over 5 s"
        if reason is not None:
            self.dropped[reason] += 1
            self._entries.pop(icao, None)
            return False
        callsign = m.callsign
        if isinstance(callsign, bytes):
            callsign = callsign.decode("ascii", "replace")
        self.heard.add(icao)
        self._entries[icao] = Traffic(
            icao=icao,
            lat_deg=lat,
            lon_deg=lon,
            altitude_m=alt_m,
            altitude_type=int(m.altitude_type),
            heading_deg=m.heading / 100.0,
            hor_velocity_m_s=m.hor_velocity / 100.0,
            ver_velocity_m_s=m.ver_velocity / 100.0,
            callsign=callsign.rstrip("\x00 "),
            emitter_type=int(m.emitter_type),
            squawk=int(m.squawk),
            flags=int(m.flags),
            distance_m=dist,
            received_s=now_s - float(m.tslc),  # last update
        )
        return True

    def current(self, now_s: float) -> dict[int, Traffic]:
        """Entries heard within the timeout."""
        return {k: t for k, t in self._entries.items() if now_s - t.received_s <= self.timeout_s}
