"""Flight-mode numbers of the two flight stacks the sim imitates, and our names for them.

ArduCopter puts its mode number in HEARTBEAT.custom_mode; PX4 packs main_mode << 16 and
sub_mode << 24. MAVSDK reads both (its flight_mode.cpp maps Copter AUTO to MISSION, LOITER
to HOLD, PX4 AUTO.MISSION to MISSION), so these numbers are what a ground station sees.
"""

from __future__ import annotations

# ArduCopter custom_mode numbers (ArduCopter/mode.h).
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,  # entered only by ADS-B avoidance (mavlink_bridge.sim.avoidance)
    "SMART_RTL": 21,
}
COPTER_MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}
# Modes the sim flies. Without a pilot the manual ones hold position and height.
FLOWN_MODES = frozenset(
    {"STABILIZE", "ALT_HOLD", "AUTO", "GUIDED", "LOITER", "RTL", "LAND", "POSHOLD", "BRAKE",
     "TAKEOFF"}
)
# PX4 (main_mode, sub_mode) <-> our mode names (px4_custom_mode.h).
PX4_MODES: dict[str, tuple[int, int]] = {
    "STABILIZE": (1, 0),  # MANUAL
    "ALT_HOLD": (2, 0),  # ALTCTL
    "POSHOLD": (3, 0),  # POSCTL
    "LOITER": (4, 3),  # AUTO_LOITER (Hold)
    "TAKEOFF": (4, 2),
    "AUTO": (4, 4),  # AUTO_MISSION
    "RTL": (4, 5),
    "LAND": (4, 6),
    "GUIDED": (6, 0),  # OFFBOARD
}
PX4_EXTRA = {(7, 0): "STABILIZE", (4, 1): "LOITER", (4, 0): "LOITER", (5, 0): "STABILIZE"}



def encode_mode(flavor: str, mode: str) -> int:
    """Our mode name -> HEARTBEAT.custom_mode for a flavour."""
    if flavor == "px4":
        main, sub = PX4_MODES.get(mode, PX4_MODES["LOITER"])
        return (main << 16) | (sub << 24)
    return COPTER_MODES.get(mode, COPTER_MODES["LOITER"] if mode == "TAKEOFF" else 0)


def decode_mode(flavor: str, custom_mode: int, sub_mode: int | None = None) -> str | None:
    """HEARTBEAT/SET_MODE custom mode -> our mode name, or None if unknown."""
    if flavor == "px4":
        if sub_mode is None:
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        else:
            main, sub = custom_mode, sub_mode
        for name, pair in PX4_MODES.items():
            if pair == (main, sub):
                return name
        return PX4_EXTRA.get((main, sub))
    return COPTER_MODE_NAMES.get(custom_mode)
