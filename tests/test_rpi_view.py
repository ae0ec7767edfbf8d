"""Buildings files to ENU boxes, and traffic to sudden obstacles and UAV counts."""

from __future__ import annotations

import json

import numpy as np
import pymap3d
import pytest
from helpers import ORIGIN

from adsb.types import UAV_CATEGORY, Aircraft
from planner.airspace import Airspace
from planner.geometry import Box
from rpi.broadcast import (
    BroadcastError,
    RelayedPicture,
    encode_broadcast,
    parse_broadcast,
    relay_of,
)
from rpi.buildings import BuildingsError, load_obstacles
from rpi.view import TrafficPolicy, traffic_obstacles, uav_counts

AIRSPACE = Airspace(Box((0.0, 0.0, 0.0), (1000.0, 1000.0, 250.0)), (5, 5, 5))


def _lla(e, n, u):
    lat, lon, h = pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    return float(lat), float(lon), float(h)


def _ring(e0, n0, e1, n1):
    pts = [_lla(e0, n0, 0), _lla(e1, n0, 0), _lla(e1, n1, 0), _lla(e0, n1, 0), _lla(e0, n0, 0)]
    return [[lon, lat] for lat, lon, _ in pts]


def test_our_json_boxes_load(tmp_path):
    p = tmp_path / "b.json"
    p.write_text(json.dumps({"static_obstacles": [{"min": [10, 20, 0], "size": [5, 6, 30]}]}))
    boxes = load_obstacles(p, *vars(ORIGIN).values())
    assert boxes == [Box((10.0, 20.0, 0.0), (5.0, 6.0, 30.0))]


def test_geojson_footprints_become_enu_boxes_with_their_heights(tmp_path):
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"height_m": 42},
         "geometry": {"type": "Polygon", "coordinates": [_ring(100, 200, 150, 260)]}},
        {"type": "Feature", "properties": {"height": "100 ft"},
         "geometry": {"type": "Polygon", "coordinates": [_ring(300, 300, 320, 330)]}},
        {"type": "Feature", "properties": {"building:levels": 4},
         "geometry": {"type": "MultiPolygon", "coordinates": [[_ring(500, 10, 540, 50)]]}},
        {"type": "Feature", "properties": {},
         "geometry": {"type": "Polygon", "coordinates": [_ring(700, 700, 710, 720)]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point",
                                                           "coordinates": [4.0, 52.0]}},
    ]}
    p = tmp_path / "b.geojson"
    p.write_text(json.dumps(doc))
    boxes = load_obstacles(p, *vars(ORIGIN).values(), default_height_m=12.0)
    assert len(boxes) == 4
    want = [((100, 200), (50, 60), 42.0), ((300, 300), (20, 30), 30.48),
            ((500, 10), (40, 40), 12.0), ((700, 700), (10, 20), 12.0)]
    for b, (lo, size, h) in zip(boxes, want, strict=True):
        np.testing.assert_allclose(b.min_m[:2], lo, atol=0.05)
        np.testing.assert_allclose(b.size_m[:2], size, atol=0.05)
        assert b.min_m[2] == 0.0
        assert b.size_m[2] == pytest.approx(h)


@pytest.mark.parametrize(("doc", "needle"), [
    ({"static_obstacles": [{"min": [0, 0, 0], "size": [1, -1, 1]}]}, "static_obstacles[0].size"),
    ({"static_obstacles": [{"min": [0, 0], "size": [1, 1, 1]}]}, "static_obstacles[0].min"),
    ({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {
        "height": "tall"}, "geometry": {"type": "Polygon", "coordinates": [
            [[4.0, 52.0], [4.001, 52.0], [4.001, 52.001], [4.0, 52.0]]]}}]},
     "features[0].properties.height"),
    ({"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {
        "type": "Polygon", "coordinates": [[[4.0, 95.0], [4.1, 52.0], [4.0, 52.1]]]}}]},
     "features[0].geometry.coordinates[0][0]"),
    ([1, 2], "static_obstacles[0]"),
])
def test_bad_obstacle_files_name_the_feature(tmp_path, doc, needle):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(BuildingsError) as e:
        load_obstacles(p, *vars(ORIGIN).values())
    assert needle in str(e.value) and "bad.json" in str(e.value)


def _aircraft(icao, e, n, u, gs_kt=None, track_deg=None, vr_fpm=None, t_s=100.0):
    lat, lon, h = _lla(e, n, u)
    return Aircraft(icao=icao, lat_deg=lat, lon_deg=lon, alt_geom_ft=h / 0.3048, gs_kt=gs_kt,
                    track_deg=track_deg, vr_fpm=vr_fpm, last_seen_s=t_s, last_pos_s=t_s)


def test_aircraft_safety_box_is_swept_along_its_velocity():
    policy = TrafficPolicy(lookahead_s=10.0, margin_h_m=20.0, margin_v_m=10.0)
    # 97.19 kt = 50 m/s due east.
    ac = _aircraft(0xABCDEF, 400, 500, 100, gs_kt=50 / (1852 / 3600), track_deg=90.0, vr_fpm=0)
    boxes = traffic_obstacles([ac], ORIGIN, AIRSPACE, now_s=102.0, policy=policy)
    b = boxes[0xABCDEF]
    # From the fix (t=100) to now + lookahead (t=112): 12 s * 50 m/s = 600 m east.
    np.testing.assert_allclose(b.min_m, (380, 480, 90), atol=0.5)
    np.testing.assert_allclose(b.max_m, (1000, 520, 110), atol=0.5)  # clipped at the east edge


def test_uav_traffic_is_no_obstacle_when_the_policy_leaves_it_to_the_autopilot():
    uav = _aircraft(7, 200, 800, 60)
    uav.category = UAV_CATEGORY
    unknown = _aircraft(8, 300, 800, 60)  # no category heard yet: still an obstacle
    plane = _aircraft(9, 400, 800, 60)
    plane.category = 0xA1
    both = [uav, unknown, plane]
    assert set(traffic_obstacles(both, ORIGIN, AIRSPACE, 100.0, TrafficPolicy())) == {7, 8, 9}
    fleet = TrafficPolicy(uav_obstacles=False)
    assert set(traffic_obstacles(both, ORIGIN, AIRSPACE, 100.0, fleet)) == {8, 9}
    # It still counts in its cell.
    assert uav_counts(both, ORIGIN, AIRSPACE).sum() == 3


def test_far_stale_own_and_positionless_aircraft_are_not_obstacles():
    policy = TrafficPolicy(near_m=500.0, stale_s=30.0)
    far = _aircraft(1, 5000, 500, 100)
    stale = _aircraft(2, 500, 500, 100, t_s=10.0)
    own = _aircraft(3, 500, 500, 100)
    nopos = Aircraft(icao=4, alt_baro_ft=500, last_seen_s=100.0)
    near = _aircraft(5, 1200, 500, 100)  # 200 m outside, box does not reach in: dropped
    inside = _aircraft(6, 200, 800, 60)
    boxes = traffic_obstacles([far, stale, own, nopos, near, inside], ORIGIN, AIRSPACE,
                              now_s=100.0, policy=policy, own_icao=3)
    assert set(boxes) == {6}
    assert boxes[6].contains((200, 800, 60))


def test_uav_counts_per_cell_take_the_larger_of_ours_and_the_broadcast():
    a = [_aircraft(1, 250, 50, 30), _aircraft(2, 260, 60, 30), _aircraft(3, 900, 900, 240)]
    counts = uav_counts(a, ORIGIN, AIRSPACE, broadcast_counts={"2": 1, "27": 3})
    assert counts[2 - 1] == 2  # cell 2 holds aircraft 1 and 2; the broadcast's 1 is the same
    assert counts[27 - 1] == 3
    assert counts[125 - 1] == 1
    assert counts.sum() == 6


def test_broadcast_round_trip_and_errors():
    box = Box((100.0, 200.0, 30.0), (20.0, 20.0, 20.0))
    b = parse_broadcast(encode_broadcast({"bird": box}, {"27": 2}))
    assert b.obstacles == {"bird": box} and b.uav_counts == {"27": 2}
    with pytest.raises(BroadcastError, match=r"obstacles\[0\].size"):
        parse_broadcast(b'{"obstacles": [{"min": [0,0,0], "size": [0,1,1]}]}')
    with pytest.raises(BroadcastError, match="not JSON"):
        parse_broadcast(b"\xff")


def test_relayed_traffic_round_trip_keeps_position_velocity_and_category():
    ac = _aircraft(0xA10007, 300, 400, 60, gs_kt=9.72, track_deg=45.0, vr_fpm=100.0, t_s=98.5)
    ac.category = UAV_CATEGORY
    (t,) = parse_broadcast(encode_broadcast(traffic=[relay_of(ac, now_s=100.0)])).traffic
    assert t.icao == 0xA10007 and t.category == "B6" and t.age_s == pytest.approx(1.5)
    pic = RelayedPicture(stale_s=60.0)
    pic.update([t], now_s=500.0)  # the receiver's own clock: only the age carries over
    (got,) = pic.merged([], 500.0)
    assert got.last_pos_s == pytest.approx(498.5) and got.category == UAV_CATEGORY
    for f in ("lat_deg", "lon_deg", "gs_kt", "track_deg", "vr_fpm"):
        assert getattr(got, f) == pytest.approx(getattr(ac, f), abs=1e-6), f
    assert got.alt_geom_ft == pytest.approx(ac.alt_geom_ft, abs=0.05)  # sent to the cm
    assert relay_of(Aircraft(icao=5, alt_baro_ft=100.0), 1.0) is None  # no position


def test_relayed_picture_keeps_what_is_fresher_and_drops_the_stale():
    pic = RelayedPicture(stale_s=10.0)
    mine = _aircraft(1, 100, 100, 50, t_s=100.0)
    relayed = relay_of(_aircraft(1, 120, 100, 50, t_s=95.0), now_s=100.0)
    other = relay_of(_aircraft(2, 500, 500, 50, t_s=99.0), now_s=100.0)
    assert relayed is not None and other is not None
    pic.update([relayed, other], now_s=100.0)
    out = {a.icao: a for a in pic.merged([mine], 100.0)}
    assert out[1] is mine and out[2].pos_method == "relay"  # ours is fresher for aircraft 1
    assert {a.icao for a in pic.merged([], 108.5)} == {2}  # aircraft 1's relay went stale
    assert pic.merged([], 120.0) == [] and len(pic) == 0


@pytest.mark.parametrize("doc, field", [
    (b'{"traffic": {}}', "traffic"),
    (b'{"traffic": [{"icao": "XYZ", "lat_deg": 1, "lon_deg": 1, "alt_m": 1, "age_s": 0}]}',
     r"traffic\[0\].icao"),
    (b'{"traffic": [{"icao": "ABCDEF", "lat_deg": 91, "lon_deg": 1, "alt_m": 1, "age_s": 0}]}',
     r"traffic\[0\].lat_deg"),
    (b'{"traffic": [{"icao": "ABCDEF", "lat_deg": 1, "lon_deg": 1, "alt_m": 1}]}',
     r"traffic\[0\].age_s"),
    (b'{"traffic": [{"icao": "ABCDEF", "lat_deg": 1, "lon_deg": 1, "alt_m": 1, "age_s": 0,'
     b' "category": "E1"}]}', r"traffic\[0\].category"),
])
def test_bad_relayed_traffic_is_refused_naming_the_field(doc, field):
    with pytest.raises(BroadcastError, match=field):
        parse_broadcast(doc)
