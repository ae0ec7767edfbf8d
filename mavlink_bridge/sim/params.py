"""The simulated vehicle's parameters: a small real ArduCopter-named set that drives the sim."""

from __future__ import annotations

import math
from dataclasses import dataclass

# MAV_PARAM_TYPE values.
PARAM_INT8 = 2
PARAM_INT16 = 4
PARAM_INT32 = 6
PARAM_REAL32 = 9
_INT_TYPES = {
    PARAM_INT8: (-128, 127),
    PARAM_INT16: (-32768, 32767),
    PARAM_INT32: (-(2**31), 2**31 - 1),
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its type, default, range and what it does here."""

    name: str
    param_type: int
    default: float
    lo: float
    hi: float
    doc: str


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", PARAM_INT16, 1, 1, 255, "MAVLink system id of this vehicle"),
    ParamSpec("FRAME_CLASS", PARAM_INT8, 1, 0, 15, "1 = quad"),
    ParamSpec("FRAME_TYPE", PARAM_INT8, 1, 0, 18, "1 = X"),
    ParamSpec("ARMING_CHECK", PARAM_INT32, 1, 0, 2**31 - 1, "pre-arm checks (GPS fix)"),
    ParamSpec("AUTO_OPTIONS", PARAM_INT32, 0, 0, 255, "bit0 arm in AUTO, bit1 take off in AUTO"),
    ParamSpec("WPNAV_SPEED", PARAM_REAL32, 500, 10, 2000, "cruise speed in missions, cm/s"),
    ParamSpec("WPNAV_SPEED_UP", PARAM_REAL32, 250, 10, 1000, "climb rate, cm/s"),
    ParamSpec("WPNAV_SPEED_DN", PARAM_REAL32, 150, 10, 500, "descent rate, cm/s"),
    ParamSpec("WPNAV_ACCEL", PARAM_REAL32, 250, 50, 500, "horizontal acceleration, cm/s/s"),
    ParamSpec("WPNAV_RADIUS", PARAM_REAL32, 200, 5, 1000, "waypoint radius, cm"),
    ParamSpec("ATC_RATE_Y_MAX", PARAM_REAL32, 90, 1, 1080, "turn (track) rate limit, deg/s"),
    ParamSpec("LAND_SPEED", PARAM_INT16, 50, 30, 200, "final descent rate, cm/s"),
    ParamSpec("LAND_ALT_LOW", PARAM_INT16, 1000, 100, 10000, "slow-descent height, cm"),
    ParamSpec("RTL_ALT", PARAM_INT32, 1500, 200, 300000, "return altitude, cm"),
    ParamSpec("PILOT_TKOFF_ALT", PARAM_REAL32, 0, 0, 1000, "default takeoff height, cm"),
    ParamSpec("DISARM_DELAY", PARAM_INT8, 0, 0, 127,
              "auto-disarm on the ground after s (ArduCopter: 10; sim default 0 = off)"),
    ParamSpec("BATT_CAPACITY", PARAM_INT32, 5200, 0, 100000, "battery capacity, mAh"),
    ParamSpec("ADSB_TYPE", PARAM_INT8, 0, 0, 10, "1: consume ADSB_VEHICLE (0: off, the default)"),
    ParamSpec("ADSB_LIST_RADIUS", PARAM_INT32, 10000, 1, 100000, "ADS-B traffic radius, m"),
    ParamSpec("ADSB_LIST_ALT", PARAM_INT16, 0, 0, 32767, "ADS-B traffic altitude band, m (0: all)"),
    ParamSpec("ADSB_ICAO_ID", PARAM_INT32, 0, -1, 16777215, "own ICAO address (ADS-B OUT)"),
    ParamSpec("ADSB_EMIT_TYPE", PARAM_INT8, 14, 0, 19, "emitter type: 14 = UAV"),
    # ADS-B avoidance (AP_Avoidance, mavlink_bridge.sim.avoidance); ArduCopter's defaults.
    ParamSpec("AVD_ENABLE", PARAM_INT8, 0, 0, 1, "1: avoid ADS-B traffic (needs ADSB_TYPE=1)"),
    ParamSpec("AVD_F_ACTION", PARAM_INT8, 1, 0, 6,
              "on a collision threat: 0 none, 1 report, 2 climb/descend, 3 move horizontally, "
              "4 move perpendicularly, 5 RTL, 6 hover"),
    ParamSpec("AVD_W_ACTION", PARAM_INT8, 1, 0, 1, "on a warning: 0 none, 1 report"),
    ParamSpec("AVD_F_RCVRY", PARAM_INT8, 2, 0, 3,
              "after a threat: 0 stay, 1 previous mode, 2 RTL, 3 AUTO if it was, else stay"),
    ParamSpec("AVD_OBS_MAX", PARAM_INT8, 20, 1, 127, "obstacles tracked at most"),
    ParamSpec("AVD_W_TIME", PARAM_INT16, 30, 0, 255, "warning horizon, s"),
    ParamSpec("AVD_F_TIME", PARAM_INT16, 30, 0, 255, "threat horizon, s"),
    ParamSpec("AVD_W_DIST_XY", PARAM_INT32, 300, 0, 100000, "warned closest approach, horiz., m"),
    ParamSpec("AVD_F_DIST_XY", PARAM_INT32, 100, 0, 100000, "threat closest approach, horiz., m"),
    ParamSpec("AVD_W_DIST_Z", PARAM_INT32, 300, 0, 100000, "warning closest approach, vertical, m"),
    ParamSpec("AVD_F_DIST_Z", PARAM_INT32, 100, 0, 100000, "threat closest approach, vertical, m"),
    ParamSpec("AVD_F_ALT_MIN", PARAM_INT32, 0, 0, 100000, "only report below, m AMSL (0: off)"),
    ParamSpec("SIM_SPEEDUP", PARAM_REAL32, 1, 0.01, 1000, "simulation speed-up"),
)


class ParamError(ValueError):
    """A parameter name or value was refused."""


class Params:
    """Parameter table in a fixed index order (PARAM_VALUE.param_index is stable)."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._specs = {s.name: s for s in SPECS}
        self._order = [s.name for s in SPECS]
        self._values = {s.name: float(s.default) for s in SPECS}
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> list[str]:
        """Names in index order."""
        return list(self._order)

    def spec(self, name: str) -> ParamSpec:
        """The spec of one parameter."""
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"no parameter named {name!r}") from None

    def index(self, name: str) -> int:
        """Index of a parameter."""
        self.spec(name)
        return self._order.index(name)

    def name_at(self, index: int) -> str:
        """Name at an index."""
        if not 0 <= index < len(self._order):
            raise ParamError(f"param_index {index} out of range 0..{len(self._order) - 1}")
        return self._order[index]

    def get(self, name: str) -> float:
        """Current value."""
        self.spec(name)
        return self._values[name]

    def set(self, name: str, value: float) -> float:
        """Set a value after checking type and range; return the value as stored."""
        spec = self.spec(name)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{name}={value!r}: must be finite")
        if spec.param_type in _INT_TYPES:
            value = float(round(value))
        if not spec.lo <= value <= spec.hi:
            raise ParamError(f"{name}={value:g}: outside {spec.lo:g}..{spec.hi:g}")
        self._values[name] = value
        return value
