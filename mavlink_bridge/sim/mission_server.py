"""The vehicle side of the MAVLink mission protocol (upload, download, clear, set current).

Follows the MAVLink mission-protocol rules: the vehicle drives an upload by requesting each
item in turn, re-requests on a 250 ms item timeout up to 5 times and then cancels (or, as the
vehicle sets it for its flavor, re-requests and cancels on the autopilot's own timings), drops
and re-requests out-of-order items, and only replaces the held plan once the last item is in
and accepted. Downloads are served statelessly, so repeated or re-ordered requests just work.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from pymavlink.dialects.v20.ardupilotmega import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_UNSUPPORTED,
)

from mavlink_bridge.limits import mav_enum
from mavlink_bridge.mission import FLOAT_FRAME, unscale_xy
from mavlink_bridge.sim.mission_store import (
    MISSION_INVALID_MISSION_TYPE,
    MISSION_TYPES,
    MissionItem,
    MissionStore,
    item_from_message,
    validate_item,
)

if TYPE_CHECKING:
    from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

log = logging.getLogger(__name__)

# Every MAV_CMD the dialect defines; an item with any other command is refused, as ArduPilot's
# AP_Mission refuses what it cannot convert.
KNOWN_COMMANDS = mav_enum("MAV_CMD")
ITEM_TIMEOUT_S = 0.25  # mission protocol: timeout for mission items
MAX_RETRIES = 5  # mission protocol: maximum retries
# What the autopilots do instead (their MissionItemProtocol / mavlink_mission sources):
# ArduPilot re-requests an item after 1 s (plus its stream slow-down) and cancels an upload
# 8 s after the last item came; PX4 re-requests after 250 ms and cancels after 5 s.
UPLOAD_TIMING_S = {"ardupilot": (1.0, 8.0), "px4": (0.25, 5.0)}  # (re-request, cancel)


@dataclass
class _Upload:
    partner: tuple[int, int]
    mission_type: int
    count: int
    kind: str
    items: list[MissionItem] = field(default_factory=list)
    deadline_s: float = 0.0
    retries_left: int = MAX_RETRIES
    last_item_s: float = 0.0  # when the last item (or the count) came

    @property
    def expected(self) -> int:
        return len(self.items)


class MissionServer:
    """Serves mission transfers to any number of ground stations over one encoder."""

    def __init__(
        self,
        store: MissionStore,
        mav: mavlink2.MAVLink,
        send: Callable[[MAVLink_message, object], None],
        *,
        home_item: Callable[[], MissionItem] | None = None,
        current_seq: Callable[[], int] = lambda: 0,
        can_clear: Callable[[], bool] = lambda: True,
        on_change: Callable[[int], None] = lambda mission_type: None,
        request_kind: str = "int",
        item_timeout_s: float = ITEM_TIMEOUT_S,
        retries: int = MAX_RETRIES,
        cancel_after_s: float | None = None,
        answer_uploads: bool = True,
        upload_refusal: Callable[[], int | None] = lambda: None,
    ) -> None:
        if request_kind not in ("int", "legacy"):
            raise ValueError(f"request_kind={request_kind!r}: must be 'int' or 'legacy'")
        self.store = store
        self.mav = mav  # a pymavlink MAVLink instance, used only to build messages
        self.send = send  # send(message, peer): peer None means every connected client
        self._peers: dict[tuple[int, int], object] = {}  # ground station -> its socket/address
        self.home_item = home_item  # ArduPilot: seq 0 is served as the current home
        self.current_seq = current_seq
        self.can_clear = can_clear
        self.on_change = on_change
        self.request_kind = request_kind
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        # Given: re-request every item_timeout_s and cancel cancel_after_s after the last item
        # (an autopilot's way); None: cancel after `retries` re-requests (the protocol's).
        self.cancel_after_s = cancel_after_s
        self.answer_uploads = answer_uploads  # False: a vehicle that never acks (fault tests)
        self.upload_refusal = upload_refusal  # a MAV_MISSION_RESULT refusing MISSION_COUNT now
        self._upload: _Upload | None = None
        self._last_done: tuple[tuple[int, int], int, MissionItem] | None = None
        self.stats = {"requests_sent": 0, "re_requests": 0, "uploads": 0, "cancelled": 0}

    # ---- served view ----------------------------------------------------------------------

    def served(self, mission_type: int) -> list[MissionItem]:
        """The plan as a download returns it (home at seq 0 for ArduPilot missions)."""
        items = list(self.store.items(mission_type))
        if mission_type == MAV_MISSION_TYPE_MISSION and self.home_item is not None:
            home = self.home_item()
            items = [home] + items[1:] if items else [home]
        return items

    # ---- dispatch ---------------------------------------------------------------------------

    def handle(self, msg: MAVLink_message, now_s: float) -> bool:
        """Handle one mission-protocol message; return True if it was one."""
        kind = msg.get_type()
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear,
            "MISSION_ACK": self._on_ack,
        }.get(kind)
        if handler is None:
            return False
        self._peers[self._partner(msg)] = getattr(msg, "_sim_peer", None)
        handler(msg, now_s)
        return True

    def _send_to(self, partner: tuple[int, int], msg: MAVLink_message) -> None:
        """Replies go back to the ground station's own connection only."""
        self.send(msg, self._peers.get(partner))

    def poll(self, now_s: float) -> None:
        """Re-request on timeout; cancel after the retries are used up."""
        up = self._upload
        if up is None or now_s < up.deadline_s:
            return
        if (up.retries_left <= 0 if self.cancel_after_s is None
                else now_s - up.last_item_s >= self.cancel_after_s):
            log.warning(
                "mission upload from %s timed out at item %d of %d; cancelled",
                up.partner, up.expected, up.count,
            )
            self._ack(up.partner, MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            self._upload = None
            self.stats["cancelled"] += 1
            return
        up.retries_left -= 1
        self.stats["re_requests"] += 1
        self._request(up, now_s)

    # ---- upload -----------------------------------------------------------------------------

    @staticmethod
    def _partner(msg: MAVLink_message) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._send_to(partner, self.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))  # noqa: E501

    def _request(self, up: _Upload, now_s: float) -> None:
        sysid, compid = up.partner
        if up.kind == "legacy":
            msg = self.mav.mission_request_encode(sysid, compid, up.expected, up.mission_type)
        else:
            msg = self.mav.mission_request_int_encode(sysid, compid, up.expected, up.mission_type)
        self._send_to(up.partner, msg)
        self.stats["requests_sent"] += 1
        up.deadline_s = now_s + self.item_timeout_s

    def _on_count(self, msg: MAVLink_message, now_s: float) -> None:
        partner = self._partner(msg)
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        count = int(msg.count)
        if not self.answer_uploads:
            return
        if mission_type not in MISSION_TYPES:
            self._ack(partner, MISSION_INVALID_MISSION_TYPE, mission_type)
            return
        up = self._upload
        if up is not None and up.partner != partner:
            self._ack(partner, MAV_MISSION_DENIED, mission_type)  # someone else is uploading
            return
        if (
            up is not None
            and up.mission_type == mission_type
            and up.count == count
            and up.expected == 0
        ):
            # The ground station re-sent MISSION_COUNT: our first request was lost.
            self._request(up, now_s)
            return
        refusal = self.upload_refusal() if mission_type == MAV_MISSION_TYPE_MISSION else None
        if refusal is not None:
            self._ack(partner, refusal, mission_type)  # e.g. ArduPilot before its GPS fix
            self._upload = None
            return
        if count > self.store.max_items:
            self._ack(partner, MAV_MISSION_NO_SPACE, mission_type)
            self._upload = None
            return
        if count == 0:
            # An empty upload clears the plan.
            self._upload = None
            self.store.clear(mission_type)
            self.on_change(mission_type)
            self._ack(partner, MAV_MISSION_ACCEPTED, mission_type)
            return
        self._upload = _Upload(partner, mission_type, count, self.request_kind,
                               retries_left=self.retries, last_item_s=now_s)
        self._request(self._upload, now_s)

    def _on_item(self, msg: MAVLink_message, now_s: float) -> None:
        partner = self._partner(msg)
        up = self._upload
        try:
            item = item_from_message(msg)
        except ValueError:
            # A legacy MISSION_ITEM whose float position cannot be scaled (NaN, inf).
            if up is not None and up.partner == partner:
                self._ack(partner, MAV_MISSION_INVALID_PARAM5_X, up.mission_type)
                self._upload = None
            return
        if up is None or up.partner != partner or up.mission_type != item.mission_type:
            done = self._last_done
            if (
                done is not None
                and done[0] == partner
                and done[1] == item.mission_type
                and done[2].seq == item.seq
            ):
                # The last item again: our ACK was lost, so the ground station re-sent it.
                self._ack(partner, MAV_MISSION_ACCEPTED, item.mission_type)
            return
        if item.seq != up.expected:
            # Duplicate or out of order: drop it and ask for the one we need.
            self._request(up, now_s)
            return
        result = validate_item(item) if item.command in KNOWN_COMMANDS else MAV_MISSION_UNSUPPORTED
        if result != MAV_MISSION_ACCEPTED:
            log.info("mission item %d refused: result %d", item.seq, result)
            self._ack(partner, result, up.mission_type)
            self._upload = None  # the held plan stays as it was
            return
        up.items.append(item)
        up.retries_left = self.retries
        up.last_item_s = now_s
        if up.expected < up.count:
            self._request(up, now_s)
            return
        # Complete: only now does the new plan replace the old one.
        self.store.replace(up.mission_type, up.items)
        self._upload = None
        self._last_done = (partner, item.mission_type, item)
        self.stats["uploads"] += 1
        self.on_change(item.mission_type)
        self._ack(partner, MAV_MISSION_ACCEPTED, item.mission_type)

    def _on_ack(self, msg: MAVLink_message, now_s: float) -> None:
        up = self._upload
        if up is None or up.partner != self._partner(msg):
            return  # e.g. the ack that ends a download: nothing to do
        result = int(msg.type)
        if result == MAV_MISSION_UNSUPPORTED and up.kind == "legacy":
            # An int-only client nacks MISSION_REQUEST: ask again with MISSION_REQUEST_INT.
            up.kind = "int"
            self._request(up, now_s)
            return
        if result != MAV_MISSION_ACCEPTED:
            log.info("mission upload cancelled by %s (result %d)", up.partner, result)
            self._upload = None

    # ---- download ---------------------------------------------------------------------------

    def _on_request_list(self, msg: MAVLink_message, now_s: float) -> None:
        partner = self._partner(msg)
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        if mission_type not in MISSION_TYPES:
            self._ack(partner, MISSION_INVALID_MISSION_TYPE, mission_type)
            return
        count = len(self.served(mission_type))
        self._send_to(partner, self.mav.mission_count_encode(partner[0], partner[1], count, mission_type))  # noqa: E501

    def _on_request(self, msg: MAVLink_message, now_s: float) -> None:
        partner = self._partner(msg)
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        seq = int(msg.seq)
        if mission_type not in MISSION_TYPES:
            self._ack(partner, MISSION_INVALID_MISSION_TYPE, mission_type)
            return
        items = self.served(mission_type)
        if not 0 <= seq < len(items):
            self._ack(partner, MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        it = items[seq]
        is_current = mission_type == MAV_MISSION_TYPE_MISSION and seq == self.current_seq()
        current = 1 if is_current else 0
        if msg.get_type() == "MISSION_REQUEST":
            # Answer in kind: legacy MISSION_ITEM carries degrees as floats.
            x, y = unscale_xy(it.frame, it.x, it.y)
            frame = FLOAT_FRAME.get(it.frame, it.frame)
            out = self.mav.mission_item_encode(
                partner[0], partner[1], seq, frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, x, y, it.z, mission_type,
            )
        else:
            out = self.mav.mission_item_int_encode(
                partner[0], partner[1], seq, it.frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type,
            )
        self._send_to(partner, out)

    # ---- clear ------------------------------------------------------------------------------

    def _on_clear(self, msg: MAVLink_message, now_s: float) -> None:
        partner = self._partner(msg)
        mission_type = int(getattr(msg, "mission_type", 0) or 0)
        if mission_type not in MISSION_TYPES and mission_type != MAV_MISSION_TYPE_ALL:
            self._ack(partner, MISSION_INVALID_MISSION_TYPE, mission_type)
            return
        clears_mission = mission_type in (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL)
        if clears_mission and not self.can_clear():
            self._ack(partner, MAV_MISSION_DENIED, mission_type)
            return
        self.store.clear(mission_type)
        self.on_change(mission_type)
        self._ack(partner, MAV_MISSION_ACCEPTED, mission_type)


def home_mission_item(lat_deg: float, lon_deg: float, alt_m: float) -> MissionItem:
    """ArduPilot's seq-0 home item: NAV_WAYPOINT in MAV_FRAME_GLOBAL, altitude above MSL."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        raise ValueError("home position must be finite")
    return MissionItem(
        seq=0,
        frame=MAV_FRAME_GLOBAL,
        command=MAV_CMD_NAV_WAYPOINT,
        x=int(round(lat_deg * 1e7)),
        y=int(round(lon_deg * 1e7)),
        z=float(alt_m),
    )
