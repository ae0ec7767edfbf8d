"""The flight's progress: the phases follow only the transitions the service makes."""

from __future__ import annotations

import numpy as np
import pytest

from rpi.flight import Leg, MissionLayout, Route
from rpi.progress import FlightProgress, Phase, TransitionError


def _route() -> Route:
    return Route([Leg(1, np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0]]))], ssp_cost=1.0,
                 plan_cost=50.0)


def _layout(route: Route) -> MissionLayout:
    return MissionLayout(first_seq=2, count=len(route.waypoints()) + 3)


def test_a_flight_goes_planned_uploaded_flying_done() -> None:
    f = FlightProgress()
    assert (f.phase, f.route, f.uploaded, f.started, f.done) == (Phase.LISTENING, None, False,
                                                                 False, False)
    r = _route()
    f.planned(r)
    assert f.phase is Phase.PLANNED and f.route is r and not f.uploaded
    f.uploaded_as(_layout(r))
    assert f.uploaded and not f.started
    f.started_flying()
    assert f.uploaded and f.started
    r2 = _route()
    f.route_updated(r2, _layout(r2))
    assert f.route is r2 and f.started and not f.verify_pending
    f.route_updated(r, _layout(r), checked=False)  # not read back while the vehicle held
    assert f.route is r and f.verify_pending and f.verify_reason == "after the in-flight update"
    f.verified()
    assert not f.verify_pending
    f.finished()
    assert f.done and not f.started


def test_a_lost_mission_before_the_start_is_uploaded_again() -> None:
    f = FlightProgress()
    f.planned(_route())
    f.link_restored()
    assert not f.verify_pending  # nothing on the vehicle to check yet
    f.uploaded_as(_layout(f.route))
    f.link_restored()
    assert f.verify_pending and f.verify_reason == "after reconnect"
    f.verified()
    f.mission_lost()
    assert f.phase is Phase.PLANNED and not f.uploaded and not f.verify_pending


@pytest.mark.parametrize("step", ["uploaded", "started", "updated", "lost"])
def test_a_transition_from_the_wrong_phase_is_refused(step: str) -> None:
    f = FlightProgress()
    r = _route()
    moves = {"uploaded": lambda: f.uploaded_as(_layout(r)), "started": f.started_flying,
             "updated": lambda: f.route_updated(r, _layout(r)), "lost": f.mission_lost}
    with pytest.raises(TransitionError, match="the flight is listening"):
        moves[step]()
    assert f.phase is Phase.LISTENING
    f.planned(r)
    with pytest.raises(TransitionError):
        f.planned(r)  # one first route
