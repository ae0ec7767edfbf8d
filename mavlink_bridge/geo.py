"""Local ENU metres <-> WGS84, through pymap3d, from the airspace origin."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Origin:
    """The airspace origin: ENU (0, 0, 0) sits here; alt_m is height above MSL (taken as h)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name, value, lim in (("lat_deg", self.lat_deg, 90.0), ("lon_deg", self.lon_deg, 180.0)):
            if not math.isfinite(value) or abs(value) > lim:
                raise ValueError(f"origin {name}={value!r}: must be finite and within +-{lim:g}")
        if not math.isfinite(self.alt_m) or not -500.0 <= self.alt_m <= 9000.0:
            raise ValueError(f"origin alt_m={self.alt_m!r}: must be within -500..9000 m")


def enu_to_geodetic(enu_m: ArrayLike, origin: Origin) -> np.ndarray:
    """(N, 3) ENU metres (x east, y north, z up) -> (N, 3) lat_deg, lon_deg, alt_m."""
    a = np.asarray(enu_m, dtype=float).reshape(-1, 3)
    lat, lon, h = pymap3d.enu2geodetic(
        a[:, 0], a[:, 1], a[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.column_stack([lat, lon, h])


def geodetic_to_enu(lla: ArrayLike, origin: Origin) -> np.ndarray:
    """(N, 3) lat_deg, lon_deg, alt_m -> (N, 3) ENU metres from `origin`."""
    a = np.asarray(lla, dtype=float).reshape(-1, 3)
    if len(a) == 1:  # pymap3d takes ~1 ms on a one-row array here, ~0.1 ms on floats
        p = pymap3d.geodetic2enu(float(a[0, 0]), float(a[0, 1]), float(a[0, 2]),
                                 origin.lat_deg, origin.lon_deg, origin.alt_m)
        return np.array([p], dtype=float)
    e, n, u = pymap3d.geodetic2enu(
        a[:, 0], a[:, 1], a[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.column_stack([e, n, u])


class GeodeticTrack:
    """ENU -> WGS84 for one point that moves a little at a time (a simulated vehicle's
    position, converted at every step): pymap3d at an anchor, and to first order from it
    while the point stays within ANCHOR_RADIUS_M; one further re-anchors. The first-order
    terms are pymap3d's own differences over 1 m. Against pymap3d at every point the
    difference is under 0.1 mm (the second-order term over 10 m is d^2/R ~ 0.02 mm; the
    wire's resolution is 1e-7 deg ~ 11 mm), at a tenth of the cost or less at 5 m/s.
    """

    ANCHOR_RADIUS_M = 10.0

    def __init__(self, origin: Origin) -> None:
        self.origin = origin
        self._anchor: tuple[float, float, float] | None = None
        self._lla0 = np.zeros(3)
        self._jac = np.zeros((3, 3))  # d(lat, lon, alt) / d(e, n, u), columns e, n, u
        self.anchors = 0  # pymap3d re-anchors so far (4 conversions each)

    def _point(self, e: float, n: float, u: float) -> np.ndarray:
        o = self.origin
        return np.array(pymap3d.enu2geodetic(e, n, u, o.lat_deg, o.lon_deg, o.alt_m), float)

    def to_geodetic(self, e_m: float, n_m: float, u_m: float) -> tuple[float, float, float]:
        a = self._anchor
        r = self.ANCHOR_RADIUS_M
        if a is None or abs(e_m - a[0]) > r or abs(n_m - a[1]) > r or abs(u_m - a[2]) > r:
            a = self._anchor = (e_m, n_m, u_m)
            self._lla0 = self._point(*a)
            self._jac = np.column_stack([self._point(e_m + 1.0, n_m, u_m) - self._lla0,
                                         self._point(e_m, n_m + 1.0, u_m) - self._lla0,
                                         self._point(e_m, n_m, u_m + 1.0) - self._lla0])
            self.anchors += 1
        lla = self._lla0 + self._jac @ np.array([e_m - a[0], n_m - a[1], u_m - a[2]])
        return float(lla[0]), float(lla[1]), float(lla[2])


def ground_distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Great-circle distance (haversine, mean Earth radius), like ArduPilot's
    Location::get_distance: what its ADSB_LIST_RADIUS compares."""
    r = 6_371_008.8
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dp, dl = p2 - p1, math.radians(lon2_deg - lon1_deg)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * r * math.asin(min(1.0, math.sqrt(a)))
