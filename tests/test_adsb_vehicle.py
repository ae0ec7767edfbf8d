"""ADSB_VEHICLE forwarding: the field table, flags, emitter types, staleness, own ICAO, rate, and
the messages as a pymavlink peer on 127.0.0.1 decodes them."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from adsb.types import Aircraft
from mavlink_bridge.adsb_vehicle import (
    AdsbForwarder,
    adsb_vehicle_fields,
    emitter_type,
    is_stale,
)
from mavlink_bridge.link import MavLink, mavlink_module

ALL_FLAGS = (mav2.ADSB_FLAGS_VALID_COORDS | mav2.ADSB_FLAGS_VALID_ALTITUDE
             | mav2.ADSB_FLAGS_VALID_HEADING | mav2.ADSB_FLAGS_VALID_VELOCITY
             | mav2.ADSB_FLAGS_VALID_CALLSIGN | mav2.ADSB_FLAGS_VALID_SQUAWK
             | mav2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID | mav2.ADSB_FLAGS_BARO_VALID)


def full_aircraft(icao=0x4840D6, **kw) -> Aircraft:
    base = dict(icao=icao, callsign="KLM1023", category=0xA3, squawk=7700, lat_deg=52.2572,
                lon_deg=3.9190, alt_baro_ft=38000.0, alt_geom_ft=38575.0, gs_kt=420.0,
                track_deg=271.25, vr_fpm=-1280.0, last_seen_s=99.4, last_pos_s=99.6)
    base.update(kw)
    return Aircraft(**base)


def test_field_table_for_a_full_entry():
    f = adsb_vehicle_fields(full_aircraft(), now_s=100.0)
    assert f.ICAO_address == 0x4840D6
    assert (f.lat, f.lon) == (522572000, 39190000)  # degE7
    assert f.altitude_type == 1  # geometric when known
    assert f.altitude == round(38575.0 * 304.8)  # mm
    assert f.heading == 27125  # cdeg
    assert f.hor_velocity == round(420.0 * 1852 / 36)  # cm/s
    assert f.ver_velocity == round(-1280.0 * 0.508)  # cm/s, positive up
    assert f.callsign == b"KLM1023 "  # 8 characters
    assert f.emitter_type == 3  # A3 large -> ADSB_EMITTER_TYPE_LARGE
    assert f.tslc == 1  # 0.6 s since last message, whole seconds
    assert f.squawk == 7700
    assert f.flags == ALL_FLAGS


def test_baro_only_and_missing_fields_clear_their_flags():
    ac = Aircraft(icao=0xABCDEF, lat_deg=-33.9, lon_deg=151.2, alt_baro_ft=1500.0,
                  last_seen_s=10.0)
    f = adsb_vehicle_fields(ac, now_s=10.0)
    assert f.altitude_type == 0 and f.altitude == round(1500 * 304.8)
    assert f.flags == (mav2.ADSB_FLAGS_VALID_COORDS | mav2.ADSB_FLAGS_VALID_ALTITUDE
                       | mav2.ADSB_FLAGS_BARO_VALID)
    assert (f.heading, f.hor_velocity, f.ver_velocity, f.squawk, f.callsign) == (0, 0, 0, 0, b"")
    assert f.emitter_type == 0
    no_alt = adsb_vehicle_fields(Aircraft(icao=1, lat_deg=1.0, lon_deg=2.0), now_s=0.0)
    assert no_alt.flags == mav2.ADSB_FLAGS_VALID_COORDS


def test_no_position_means_no_message():
    assert adsb_vehicle_fields(Aircraft(icao=5, alt_baro_ft=1000.0), 0.0) is None
    assert adsb_vehicle_fields(full_aircraft(lat_deg=float("nan")), 100.0) is None
    assert adsb_vehicle_fields(full_aircraft(icao=0x1000000), 100.0) is None  # not 24-bit


@pytest.mark.parametrize(
    ("category", "expected"),
    [(None, 0), (0xA0, 0), (0xA1, 1), (0xA2, 2), (0xA5, 5), (0xA7, 7), (0xB1, 9), (0xB2, 10),
     (0xB3, 11), (0xB4, 12), (0xB6, 14), (0xB7, 15), (0xC1, 17), (0xC2, 18), (0xC3, 19),
     (0xC5, 19), (0xD1, 0)],
)
def test_emitter_type_mapping(category, expected):
    assert emitter_type(category) == expected


def test_values_are_clipped_and_wrapped():
    f = adsb_vehicle_fields(full_aircraft(track_deg=359.999, gs_kt=5000.0, vr_fpm=99999.0,
                                          squawk=7780, callsign="toolongcallsign"), 100.0)
    assert f.heading == 0  # 359.999 deg rounds to 36000 cdeg == 0
    assert f.hor_velocity == 65535 and f.ver_velocity == 32767
    assert not f.flags & mav2.ADSB_FLAGS_VALID_SQUAWK and f.squawk == 0  # 8 is not an octal digit
    assert f.callsign == b"TOOLONGC"
    old = adsb_vehicle_fields(full_aircraft(last_seen_s=0.0), now_s=1000.0)
    assert old.tslc == 255


def test_a_forwarding_radius_keeps_the_traffic_near_the_vehicle():
    near = full_aircraft(icao=0x111111, lat_deg=52.2572 + 0.0025)  # 278 m north
    far = full_aircraft(icao=0x222222, lat_deg=52.2572 + 0.0030)  # 334 m north
    fw = AdsbForwarder(link=None, own_icao=None, radius_m=300.0)
    # Until the vehicle's own position is known, everything goes.
    assert {f.ICAO_address for f in fw.due([near, far], 100.0)} == {0x111111, 0x222222}
    fw = AdsbForwarder(link=None, own_icao=None, radius_m=300.0)
    fw.own_position = (52.2572, 3.9190)
    assert [f.ICAO_address for f in fw.due([near, far], 100.0)] == [0x111111]
    with pytest.raises(ValueError, match="radius_m"):
        AdsbForwarder(link=None, own_icao=None, radius_m=-1.0)


def test_stale_and_own_icao_are_not_sent():
    now = 100.0
    fresh = full_aircraft(icao=0x111111, last_seen_s=99.0, last_pos_s=99.0)
    stale = full_aircraft(icao=0x222222, last_seen_s=94.9, last_pos_s=94.9)
    stale_pos = full_aircraft(icao=0x333333, last_seen_s=99.9, last_pos_s=94.0)
    own = full_aircraft(icao=0xC0FFEE, last_seen_s=99.9, last_pos_s=99.9)
    assert is_stale(stale, now) and is_stale(stale_pos, now) and not is_stale(fresh, now)
    fw = AdsbForwarder(link=None, own_icao=0xC0FFEE)
    due = fw.due([fresh, stale, stale_pos, own], now)
    assert [f.ICAO_address for f in due] == [0x111111]


def test_rate_is_at_least_1hz_per_aircraft_with_a_jittery_tick():
    fw = AdsbForwarder(link=None, own_icao=None, rate_hz=1.0)
    fleet = [full_aircraft(icao=0x100000 + i) for i in range(20)]
    sends = {ac.icao: [] for ac in fleet}
    t = 0.0
    while t < 30.0:
        fleet = [Aircraft(**{**ac.__dict__, "last_seen_s": t, "last_pos_s": t}) for ac in fleet]
        for f in fw.due(fleet, t):
            sends[f.ICAO_address].append(t)
        t += 0.1 + 0.013 * ((int(t * 10) * 7) % 5)  # 0.10..0.15 s tick jitter
    for times in sends.values():
        gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
        assert max(gaps) <= 1.0 + 1e-9  # never below 1 Hz
        assert min(gaps) >= 0.8 - 1e-9  # and not flooding the link
    fw.due([], t)
    assert fw._last_sent == {}  # aircraft gone from the table are forgotten


def test_forwarded_messages_decode_on_a_pymavlink_peer():
    from pymavlink import mavutil

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    link = MavLink.open(f"udpout:127.0.0.1:{port}", wait_heartbeat_s=None,
                        heartbeat_rate_hz=0.0)
    try:
        fw = AdsbForwarder(link, own_icao=0xC0FFEE)
        ac = [full_aircraft(), full_aircraft(icao=0xC0FFEE)]
        assert fw.tick(ac, now_s=100.0) == 1
        msg = peer.recv_match(type="ADSB_VEHICLE", blocking=True, timeout=3)
    finally:
        link.close()
        peer.close()
    assert msg is not None
    assert msg.get_srcComponent() == 191
    assert (msg.ICAO_address, msg.lat, msg.lon) == (0x4840D6, 522572000, 39190000)
    assert (msg.altitude_type, msg.heading, msg.callsign) == (1, 27125, "KLM1023 ")
    assert msg.ver_velocity == -650 and msg.flags == ALL_FLAGS and msg.squawk == 7700
    assert mavlink_module().MAVLINK_MSG_ID_ADSB_VEHICLE == 246 == msg.get_msgId()


def test_forwarder_rejects_bad_rate():
    with pytest.raises(ValueError, match="rate_hz"):
        AdsbForwarder(None, None, rate_hz=0.0)


def test_tick_counts_what_went_out():
    sent = []

    class Sink:
        mav = mavlink_module()

        def send_many(self, msgs):
            sent.extend(msgs)

    fw = AdsbForwarder(Sink(), own_icao=None)
    fleet = [full_aircraft(icao=0x500000 + i) for i in range(5)]
    assert fw.tick(fleet, 100.0) == 5 and len(sent) == 5
    assert fw.tick(fleet, 100.2) == 0  # not due yet
    time.sleep(0)
    assert fw.tick(fleet, 101.0) == 5 and fw.sent == 10


def test_bursts_go_out_in_batches():
    batches = []

    class Sink:
        mav = mavlink_module()

        def send_many(self, msgs):
            batches.append(len(list(msgs)))

    fw = AdsbForwarder(Sink(), own_icao=None)
    assert fw.tick([full_aircraft(icao=0x600000 + i) for i in range(40)], 100.0) == 40
    assert batches == [16, 16, 8]
