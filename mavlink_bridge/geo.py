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
    e, n, u = pymap3d.geodetic2enu(
        a[:, 0], a[:, 1], a[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.column_stack([e, n, u])


def ground_distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Great-circle distance (haversine, mean Earth radius), like ArduPilot's
    Location::get_distance: what its ADSB_LIST_RADIUS compares."""
    r = 6_371_008.8
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dp, dl = p2 - p1, math.radians(lon2_deg - lon1_deg)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * r * math.asin(min(1.0, math.sqrt(a)))
