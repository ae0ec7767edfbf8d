"""The fleet's ground station: what it relays to each UAV (rpi.fleet.radio.GroundStation)."""

from __future__ import annotations

import socket

from adsb.encode.frames import encode_kind
from adsb.types import Frame, OwnState
from adsb.units import M_PER_FT
from mavlink_bridge.geo import enu_to_geodetic
from rpi.broadcast import parse_broadcast
from rpi.fleet.radio import RELAY_RADIUS_M, GroundStation
from rpi.fleet.scenario import ORIGIN, build_scenario


def _heard(gs: GroundStation, icao: int, e_m: float, n_m: float, t_s: float) -> None:
    """The ground station decodes an even and an odd position of icao at (e, n, 60 m)."""
    lat, lon, alt = enu_to_geodetic([[e_m, n_m, 60.0]], ORIGIN)[0]
    state = OwnState(icao=icao, lat_deg=float(lat), lon_deg=float(lon), alt_ft=alt / M_PER_FT)
    for kind in ("pos_even", "pos_odd"):
        data = encode_kind(state, kind)
        assert data is not None
        gs.antenna.table.update(Frame(data=data, t_s=t_s))


def test_each_uav_is_relayed_the_traffic_near_it():
    gs = GroundStation(build_scenario(5, 1).airspace)
    near, far = 200.0, RELAY_RADIUS_M + 300.0
    _heard(gs, 0xA00001, 100.0, 100.0, 10.0)
    _heard(gs, 0xA00002, 100.0 + near, 100.0, 10.0)
    _heard(gs, 0xA00003, 100.0, 100.0 + far, 10.0)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
            s.settimeout(5.0)
        ports = [s.getsockname()[1] for s in socks]
        # UAV 1 is in the picture; the UAV on the second port (0xA0FFFF) is not.
        gs.broadcast([(ports[0], 0xA00001), (ports[1], 0xA0FFFF)], 10.5, relay=True)
        got = []
        for s in socks:
            docs = [parse_broadcast(s.recv(65536)) for _ in range(2)]  # counts, then traffic
            assert docs[0].uav_counts and not docs[0].traffic
            got.append(sorted(t.icao for t in docs[1].traffic))
    finally:
        for s in socks:
            s.close()
        gs.close()
    assert got[0] == [0xA00001, 0xA00002]  # itself and its neighbour, not the far one
    assert got[1] == [0xA00001, 0xA00002, 0xA00003]  # not located: the whole picture
