"""WGS84 <-> local ENU (mavlink_bridge.geo): pymap3d's conversion, its single-point path, and
the anchored track a simulated vehicle converts with at every step."""

from __future__ import annotations

import numpy as np
import pymap3d

from mavlink_bridge.geo import GeodeticTrack, Origin, enu_to_geodetic, geodetic_to_enu

ORIGIN = Origin(-35.363261, 149.165230, 584.0)
M_PER_DEG_LAT = 111_320.0  # enough to express a latitude difference in metres here


def _pymap3d(e: float, n: float, u: float) -> np.ndarray:
    o = ORIGIN
    return np.array(pymap3d.enu2geodetic(e, n, u, o.lat_deg, o.lon_deg, o.alt_m), float)


def test_one_point_and_many_give_the_same_conversion():
    rng = np.random.default_rng(4)
    enu = rng.uniform(-3000, 3000, (20, 3))
    lla = enu_to_geodetic(enu, ORIGIN)
    many = geodetic_to_enu(lla, ORIGIN)
    ones = np.vstack([geodetic_to_enu(p, ORIGIN) for p in lla])
    assert ones.shape == (20, 3)
    np.testing.assert_allclose(ones, many, atol=1e-6)
    np.testing.assert_allclose(many, enu, atol=1e-6)


def test_the_anchored_track_matches_pymap3d_within_a_tenth_of_a_millimetre():
    # A vehicle's walk: 5 m/s at 10 Hz for 1 km, climbing and turning, then far from home.
    track = GeodeticTrack(ORIGIN)
    rng = np.random.default_rng(7)
    p = np.zeros(3)
    heading = 0.0
    worst_m = 0.0
    for k in range(2000):
        heading += rng.normal(0, 0.05)
        p = p + 0.5 * np.array([np.sin(heading), np.cos(heading), rng.normal(0.05, 0.2)])
        if k == 1500:
            p = p + np.array([25_000.0, -40_000.0, 300.0])  # a jump: re-anchored at once
        got = np.array(track.to_geodetic(*p))
        want = _pymap3d(*p)
        cos_lat = np.cos(np.radians(want[0]))
        err_m = np.array([(got[0] - want[0]) * M_PER_DEG_LAT,
                          (got[1] - want[1]) * M_PER_DEG_LAT * cos_lat, got[2] - want[2]])
        worst_m = max(worst_m, float(np.abs(err_m).max()))
    print(f"worst {worst_m * 1000:.4f} mm, {track.anchors} anchors")
    assert worst_m < 1e-4, worst_m
    # 1 km at 10 m an anchor: ~100 re-anchors, a twentieth of the 2000 conversions.
    assert 25 < track.anchors < 200, track.anchors
