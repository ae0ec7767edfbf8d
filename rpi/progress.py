"""The flight's progress as one small state machine: which route, is it on the vehicle, is
the vehicle flying it, is it over.

    LISTENING --planned--> PLANNED --uploaded--> UPLOADED --started--> FLYING
                              ^                     |                    |
                              +-----mission_lost----+       route_updated (FLYING -> FLYING)
    any --finished--> DONE

After a link drop the vehicle may have rebooted or lost the mission: `link_restored` marks
an uploaded mission for a check (`verify_pending`, why in `verify_reason`), as does an
in-flight update not read back while the vehicle held; `verified` clears the mark.

`ReplanMemory` is what the in-flight re-planning carries from one step to the next.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from mavlink_bridge.readiness import Backoff
from planner.geometry import Box
from rpi.flight import MissionLayout, ReplanInfo, Route


class Phase(enum.Enum):
    LISTENING = "listening"  # no route yet
    PLANNED = "planned"  # a route, not (or no longer) on the vehicle
    UPLOADED = "uploaded"  # the vehicle holds the route's mission
    FLYING = "flying"  # the mission was started
    DONE = "done"  # complete, or planning gave up


class TransitionError(RuntimeError):
    """A transition the flight's state does not allow (a bug in the caller)."""


@dataclass
class FlightProgress:
    """The route, its mission layout on the vehicle and the phase; change it only through
    the transition methods."""

    phase: Phase = Phase.LISTENING
    route: Route | None = None
    layout: MissionLayout | None = None  # of the mission the vehicle holds
    verify_pending: bool = False
    verify_reason: str = ""  # why the check is pending: "after reconnect", ...

    @property
    def uploaded(self) -> bool:
        """The vehicle holds the current route's mission."""
        return self.phase in (Phase.UPLOADED, Phase.FLYING)

    @property
    def started(self) -> bool:
        return self.phase is Phase.FLYING

    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    def _expect(self, event: str, *phases: Phase) -> None:
        if self.phase not in phases:
            allowed = " or ".join(p.value for p in phases)
            raise TransitionError(f"{event}: the flight is {self.phase.value}, not {allowed}")

    def planned(self, route: Route) -> None:
        """The first route is ready."""
        self._expect("planned", Phase.LISTENING)
        self.route = route
        self.phase = Phase.PLANNED

    def uploaded_as(self, layout: MissionLayout) -> None:
        """The vehicle accepted the route's mission, laid out as `layout`."""
        self._expect("uploaded", Phase.PLANNED)
        self.layout = layout
        self.phase = Phase.UPLOADED

    def started_flying(self) -> None:
        """Armed, AUTO, mission started."""
        self._expect("started", Phase.UPLOADED)
        self.phase = Phase.FLYING

    def route_updated(self, route: Route, layout: MissionLayout, checked: bool = True) -> None:
        """In flight, the vehicle took a new route's mission (not `checked`: not read back
        yet, so marked for a check)."""
        self._expect("route updated", Phase.FLYING)
        self.route = route
        self.layout = layout
        if not checked:
            self._check("after the in-flight update")

    def _check(self, reason: str) -> None:
        self.verify_pending = True
        self.verify_reason = reason

    def mission_lost(self) -> None:
        """Before the start, the vehicle no longer holds our mission: upload it again."""
        self._expect("mission lost", Phase.UPLOADED)
        self.phase = Phase.PLANNED

    def link_restored(self) -> None:
        """The link is back after a drop: check the vehicle's mission if it had ours."""
        if self.uploaded:
            self._check("after reconnect")

    def verified(self) -> None:
        self.verify_pending = False

    def finished(self) -> None:
        """The mission is complete, or planning gave up; nothing more to do."""
        self.phase = Phase.DONE


@dataclass
class ReplanMemory:
    """What the in-flight re-planning remembers from one step to the next."""

    last_s: float = -1e9  # monotonic time of the last mission update by a re-plan
    cell_seen: int | None = None  # the cell the vehicle was last seen in (SSP window)
    count: int = 0  # re-plans tried; seeds each one's generator
    avoided: dict[str, Box] = field(default_factory=dict)  # id -> the box the route bends round
    failed: dict[str, Box] = field(default_factory=dict)  # id -> a box no detour could clear
    pending: PendingUpdate | None = None  # an in-flight update the vehicle has not taken yet


@dataclass
class PendingUpdate:
    """A re-planned route whose in-flight update failed: it is sent again, spaced by the
    backoff, until the vehicle takes it. Until then the vehicle holds where the failed update
    left it (in LOITER when its hold was set), so nothing may drop the update: a vehicle
    left holding with nobody resuming it hovers on its route until its battery runs out."""

    route: Route
    infos: list[ReplanInfo]
    holding: bool = False  # read back while the vehicle holds (_update_in_flight's check_holding)
    backoff: Backoff = field(default_factory=lambda: Backoff.within(float("inf")))
    tries: int = 1
