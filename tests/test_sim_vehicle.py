"""The simulated vehicle on real loopback sockets, driven by a raw pymavlink ground station:
heartbeat, the mission protocol (both request kinds, loss, re-ordering, errors), commands,
parameters, MAVFTP refusal, telemetry, transports and the sim-vehicle CLI."""

from __future__ import annotations

import os
import signal
import socket
import statistics
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import wait_until

os.environ["MAVLINK20"] = "1"  # before pymavlink's mavutil picks its dialect
from pymavlink import mavutil  # noqa: E402
from sim_boot import booted  # noqa: E402

from mavlink_bridge.sim.vehicle import SimVehicle  # noqa: E402
from rpi.cli import main  # noqa: E402

HOME = (52.0, 4.0, 10.0)
M = mavutil.mavlink


class Gcs:
    """A minimal ground station: pymavlink connection plus a message wait helper."""

    def __init__(self, url: str, sysid: int = 255, compid: int = 190) -> None:
        self.c = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                            dialect="ardupilotmega", autoreconnect=False)
        self.mav = self.c.mav

    def wait(self, types, timeout_s: float = 3.0, cond=lambda m: True):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.c.recv_match(type=types, blocking=True, timeout=0.05)
            if m is not None and cond(m):
                return m
        return None

    def close(self) -> None:
        self.c.close()


def vehicle(listen: str = "tcpin:127.0.0.1:0", boot: bool = True, **kw) -> SimVehicle:
    kw.setdefault("speedup", 20.0)
    v = SimVehicle(listen, *HOME, **kw).start()
    return booted(v) if boot else v


@pytest.fixture
def sim():
    v = vehicle()
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    assert g.wait("HEARTBEAT", 5) is not None
    yield v, g
    g.close()
    v.stop()


def items_for(v: SimVehicle):
    """home placeholder, takeoff 10 m, two waypoints, land (QGC WPL style)."""
    lat, lon, alt = HOME
    return [
        (0, 16, lat, lon, alt, 0.0),
        (3, 22, 0.0, 0.0, 10.0, 0.0),
        (3, 16, lat + 0.0005, lon, 15.0, 0.0),
        (3, 16, lat + 0.0005, lon + 0.0008, 15.0, 0.0),
        (3, 21, 0.0, 0.0, 0.0, 0.0),
    ]


def send_item(g: Gcs, seq: int, item, legacy: bool = False) -> None:
    frame, cmd, lat, lon, z, p1 = item
    if legacy:
        g.mav.mission_item_send(1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, lat, lon, z, 0)
    else:
        g.mav.mission_item_int_send(1, 1, seq, frame + 3 if frame in (0, 3) else frame, cmd, 0,
                                    1, p1, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), z, 0)


def upload(g: Gcs, items, legacy_items: bool = False):
    """Answer the vehicle's requests until its MISSION_ACK; return (ack, requests seen)."""
    g.mav.mission_count_send(1, 1, len(items), 0)
    kinds = []
    while True:
        m = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], 3)
        assert m is not None, "vehicle stopped answering"
        if m.get_type() == "MISSION_ACK":
            return m, kinds
        kinds.append((m.get_type(), m.seq))
        send_item(g, m.seq, items[m.seq], legacy_items)


def download(g: Gcs, legacy: bool = False):
    g.mav.mission_request_list_send(1, 1, 0)
    count = g.wait("MISSION_COUNT", 3)
    assert count is not None
    out = []
    for seq in range(count.count):
        for _ in range(5):
            if legacy:
                g.mav.mission_request_send(1, 1, seq, 0)
            else:
                g.mav.mission_request_int_send(1, 1, seq, 0)
            m = g.wait("MISSION_ITEM" if legacy else "MISSION_ITEM_INT", 1,
                       cond=lambda m, s=seq: m.seq == s)
            if m is not None:
                out.append(m)
                break
        else:
            raise AssertionError(f"item {seq} never came")
    g.mav.mission_ack_send(1, 1, 0, 0)
    return out


# ---- identity ------------------------------------------------------------------------------


def test_heartbeat_is_an_arducopter_quad_from_component_1_over_mavlink2(sim):
    v, g = sim
    hb = g.wait("HEARTBEAT", 3)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 0  # STABILIZE
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing
    assert hb.system_status == M.MAV_STATE_STANDBY


def test_px4_flavour_heartbeat_and_modes():
    v = vehicle(flavor="px4")
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    try:
        hb = g.wait("HEARTBEAT", 5)
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER (Hold)
        g.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 4, 0, 0, 0, 0)
        ack = g.wait("COMMAND_ACK", 3, cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
        assert ack.result == M.MAV_RESULT_FAILED  # MISSION without a mission
        assert v.state.mode == "LOITER"
    finally:
        g.close()
        v.stop()


# ---- mission protocol ----------------------------------------------------------------------


def test_upload_with_legacy_requests_then_download_serves_home_at_seq0(sim):
    v, g = sim
    items = items_for(v)
    ack, kinds = upload(g, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert ack.target_system == 255 and ack.target_component == 190
    assert kinds == [("MISSION_REQUEST", i) for i in range(5)]  # ArduPilot 4.7 style
    held = v.mission
    assert [it.command for it in held] == [16, 22, 16, 16, 21]
    assert held[2].x == round((HOME[0] + 0.0005) * 1e7) and held[2].z == 15.0
    got = download(g)
    assert [m.seq for m in got] == list(range(5))
    assert (got[0].frame, got[0].x, got[0].y, got[0].z) == (0, 520000000, 40000000, 10.0)
    assert [m.command for m in got] == [16, 22, 16, 16, 21]
    assert got[3].y == round((HOME[1] + 0.0008) * 1e7)
    legacy = download(g, legacy=True)
    assert legacy[2].x == pytest.approx(HOME[0] + 0.0005, abs=1e-6)  # degrees as floats
    assert legacy[2].frame == 3  # answered in kind: the float frame


def test_request_int_mode_and_legacy_items_accepted():
    v = vehicle(request_kind="int")
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    try:
        g.wait("HEARTBEAT", 5)
        ack, kinds = upload(g, items_for(v), legacy_items=True)
        assert ack.type == 0
        assert {k for k, _ in kinds} == {"MISSION_REQUEST_INT"}
        # MISSION_ITEM carries float32 degrees: ~4e-6 deg steps at 52 N (why it is deprecated).
        assert abs(v.mission[3].y - round((HOME[1] + 0.0008) * 1e7)) <= 40
    finally:
        g.close()
        v.stop()


def test_lost_and_out_of_order_items_are_re_requested(sim):
    v, g = sim
    items = items_for(v)
    g.mav.mission_count_send(1, 1, len(items), 0)
    req = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3)
    assert req.seq == 0
    send_item(g, 2, items[2])  # out of order: dropped, 0 asked again
    req = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3)
    assert req.seq == 0
    send_item(g, 0, items[0])
    req = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3)
    assert req.seq == 1
    # Say nothing: the vehicle re-requests item 1 after its 250 ms timeout.
    t0 = time.monotonic()
    again = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3)
    assert again.seq == 1 and 0.15 < time.monotonic() - t0 < 1.5
    for seq in range(1, 5):
        send_item(g, seq, items[seq])
        send_item(g, seq, items[seq])  # duplicates too
    ack = g.wait("MISSION_ACK", 3)
    assert ack.type == 0 and len(v.mission) == 5
    send_item(g, 4, items[4])  # the last item again, as if our ACK were lost
    assert g.wait("MISSION_ACK", 2).type == 0


def _silent_upload(v: SimVehicle, g: Gcs, wait_s: float) -> tuple[int, float]:
    """Start an upload and send no item: the requests seen and the seconds until the ACK."""
    g.mav.mission_count_send(1, 1, 3, 0)
    t0 = time.monotonic()
    seen = 0
    while True:
        m = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], wait_s)
        assert m is not None
        if m.get_type() == "MISSION_ACK":
            break
        seen += 1
    assert m.type == M.MAV_MISSION_OPERATION_CANCELLED
    return seen, time.monotonic() - t0


def test_silent_ground_station_gets_cancelled_and_old_plan_stays():
    # The mission protocol's timings when given: 5 re-requests 250 ms apart, then cancel.
    v = vehicle(item_timeout_s=0.25)
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    try:
        assert g.wait("HEARTBEAT", 5) is not None
        assert upload(g, items_for(v))[0].type == 0
        before = v.mission
        seen, took_s = _silent_upload(v, g, 4)
        assert seen == 6  # the request and 5 retries
        assert 1.2 < took_s < 4.0
        assert v.mission == before
    finally:
        g.close()
        v.stop()


def test_an_ardupilot_vehicle_waits_8_s_for_a_silent_ground_station(sim):
    # ArduPilot's own timings (its MissionItemProtocol): a request again every second, and
    # the upload cancelled 8 s after the count (or the last item) came.
    v, g = sim
    assert upload(g, items_for(v))[0].type == 0
    before = v.mission
    seen, took_s = _silent_upload(v, g, 4)
    assert 8 <= seen <= 10, seen
    assert 7.9 < took_s < 12.0
    assert v.mission == before


def test_bad_item_is_refused_with_the_field_and_loses_nothing(sim):
    v, g = sim
    assert upload(g, items_for(v))[0].type == 0
    before = v.mission
    bad = items_for(v)
    bad[2] = (3, 16, 91.0, 4.0, 15.0, 0.0)
    ack, _ = upload(g, bad)
    assert ack.type == M.MAV_MISSION_INVALID_PARAM5_X
    assert v.mission == before
    bad[2] = (3, 16, 52.0, 4.0, float("nan"), 0.0)
    assert upload(g, bad)[0].type == M.MAV_MISSION_INVALID_PARAM7
    bad[2] = (3, 12345, 52.0, 4.0, 20.0, 0.0)  # no such MAV_CMD
    assert upload(g, bad)[0].type == M.MAV_MISSION_UNSUPPORTED
    bad[2] = (1, 16, 10.0, 20.0, 20.0, 0.0)  # MAV_FRAME_LOCAL_NED
    assert upload(g, bad)[0].type == M.MAV_MISSION_UNSUPPORTED_FRAME
    g.mav.mission_count_send(1, 1, 60000, 0)
    assert g.wait("MISSION_ACK", 3).type == M.MAV_MISSION_NO_SPACE
    g.mav.mission_request_list_send(1, 1, 7)
    assert g.wait("MISSION_ACK", 3).type == 16  # MAV_MISSION_INVALID_MISSION_TYPE
    g.mav.mission_request_int_send(1, 1, 99, 0)
    assert g.wait("MISSION_ACK", 3).type == M.MAV_MISSION_INVALID_SEQUENCE
    assert v.mission == before


def test_clear_all_and_fence_plans(sim):
    v, g = sim
    assert upload(g, items_for(v))[0].type == 0
    g.mav.mission_clear_all_send(1, 1, 0)
    assert g.wait("MISSION_ACK", 3).type == 0
    assert v.mission == ()
    got = download(g)
    assert len(got) == 1 and got[0].frame == 0  # ArduPilot keeps home at 0 even when empty
    # A fence plan goes to its own store, untouched by the mission.
    g.mav.mission_count_send(1, 1, 1, 1)
    req = g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT"], 3)
    assert req.mission_type == 1
    g.mav.mission_item_int_send(1, 1, 0, 5, 5001, 0, 1, 4, 0, 0, 0, 520010000, 40010000, 0, 1)
    ack = g.wait("MISSION_ACK", 3)
    assert ack.type == 0 and ack.mission_type == 1
    assert len(v.store.items(1)) == 1 and v.mission == ()


def test_vehicle_that_never_answers_uploads():
    v = vehicle(answer_missions=False)
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    try:
        g.wait("HEARTBEAT", 5)
        g.mav.mission_count_send(1, 1, 3, 0)
        assert g.wait(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], 1.0) is None
    finally:
        g.close()
        v.stop()


# ---- commands and flight -------------------------------------------------------------------


def command(g: Gcs, cmd: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    g.mav.command_long_send(1, 1, cmd, 0, *p)
    return g.wait("COMMAND_ACK", 3, cond=lambda m: m.command == cmd)


def test_fly_a_mission_to_the_end_over_mavlink(sim):
    v, g = sim
    assert upload(g, items_for(v))[0].type == 0
    assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    hb = g.wait("HEARTBEAT", 3, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.system_status == M.MAV_STATE_ACTIVE
    assert command(g, M.MAV_CMD_DO_SET_MODE, 1, 3).result == M.MAV_RESULT_ACCEPTED  # AUTO
    assert command(g, M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    reached, currents, states, alts = [], set(), set(), []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and reached[-1:] != [4]:
        m = g.wait(["MISSION_ITEM_REACHED", "MISSION_CURRENT", "EXTENDED_SYS_STATE",
                    "GLOBAL_POSITION_INT"], 1)
        if m is None:
            continue
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_type() == "MISSION_CURRENT":
            currents.add(m.seq)
            assert m.total == 5
        elif m.get_type() == "EXTENDED_SYS_STATE":
            states.add(m.landed_state)
        else:
            alts.append(m.relative_alt / 1000.0)
    assert reached == [1, 2, 3, 4]
    assert {1, 2, 3, 4} <= currents
    assert {M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_LANDING} <= states
    assert max(alts) == pytest.approx(15.0, abs=0.5)
    hb = g.wait("HEARTBEAT", 3, cond=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.custom_mode == 3  # disarmed after landing, still AUTO
    s = v.state
    assert s.lat_deg == pytest.approx(HOME[0] + 0.0005, abs=2e-5)
    assert s.lon_deg == pytest.approx(HOME[1] + 0.0008, abs=3e-5)


def test_set_current_over_the_wire_and_command_int_set_home(sim):
    v, g = sim
    assert upload(g, items_for(v))[0].type == 0
    g.mav.mission_set_current_send(1, 1, 3)
    cur = g.wait("MISSION_CURRENT", 2, cond=lambda m: m.seq == 3)
    assert cur is not None and cur.mission_state == 2  # NOT_STARTED, now pointing at 3
    g.mav.mission_set_current_send(1, 1, 42)
    text = g.wait("STATUSTEXT", 2, cond=lambda m: "out of range" in m.text)
    assert text is not None and v.state.mission_seq == 3
    g.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
                           520010000, 40020000, 12.5)
    ack = g.wait("COMMAND_ACK", 2, cond=lambda m: m.command == M.MAV_CMD_DO_SET_HOME)
    assert ack.result == 0
    home = g.wait("HOME_POSITION", 3, cond=lambda m: m.latitude == 520010000)
    assert (home.longitude, home.altitude) == (40020000, 12500)
    got = download(g)
    assert (got[0].x, got[0].y, got[0].z) == (520010000, 40020000, 12.5)  # seq 0 follows home
    s = v.state
    assert (s.lat_deg, s.lon_deg) == pytest.approx(HOME[:2], abs=1e-9)  # the vehicle stayed


def test_px4_params_are_bytewise():
    v = vehicle(flavor="px4")
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    try:
        g.wait("HEARTBEAT", 5)
        g.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
        m = g.wait("PARAM_VALUE", 2)
        assert m.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 1500
        as_float = struct.unpack("<f", struct.pack("<i", 2500))[0]
        g.mav.param_set_send(1, 1, b"RTL_ALT", as_float, M.MAV_PARAM_TYPE_INT32)
        g.wait("PARAM_VALUE", 2)
        assert v.params.get("RTL_ALT") == 2500
    finally:
        g.close()
        v.stop()


def test_every_command_is_acked(sim):
    v, g = sim
    assert command(g, 31000).result == M.MAV_RESULT_UNSUPPORTED
    ack = command(g, M.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    home = g.wait("HOME_POSITION", 2)
    assert (home.latitude, home.longitude, home.altitude) == (520000000, 40000000, 10000)
    assert command(g, M.MAV_CMD_REQUEST_MESSAGE, 148).result == M.MAV_RESULT_ACCEPTED
    ver = g.wait("AUTOPILOT_VERSION", 2)
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert not ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP
    assert command(g, M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_FAILED
    assert command(g, M.MAV_CMD_DO_SET_MODE, 1, 77).result == M.MAV_RESULT_DENIED
    assert command(g, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == M.MAV_RESULT_TEMPORARILY_REJECTED  # noqa: E501
    assert command(g, M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_FAILED  # no mission
    assert command(g, M.MAV_CMD_MISSION_START, 1, 3).result == M.MAV_RESULT_DENIED  # as Copter
    assert command(g, M.MAV_CMD_DO_CHANGE_SPEED, 1, -2).result == M.MAV_RESULT_DENIED
    assert command(g, M.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0).result == 0  # climb speed
    assert v.autopilot.limits().climb_m_s == 1.0
    assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert command(g, M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0  # GUIDED
    assert command(g, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == 0
    v.wait_until(lambda s: s.rel_alt_m > 9.9, 20)
    assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_FAILED  # flying
    assert command(g, M.MAV_CMD_NAV_LAND).result == 0
    v.wait_until(lambda s: not s.armed, 40)
    text = g.wait("STATUSTEXT", 3, cond=lambda m: "Land complete" in m.text)
    assert text is not None


def test_set_mode_message_and_message_interval(sim):
    v, g = sim
    g.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)  # LOITER
    ack = g.wait("COMMAND_ACK", 3, cond=lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == 0
    assert g.wait("HEARTBEAT", 3, cond=lambda m: m.custom_mode == 5) is not None
    g.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12345)
    ack = g.wait("COMMAND_ACK", 3, cond=lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == M.MAV_RESULT_DENIED
    # 20 Hz GLOBAL_POSITION_INT on request.
    assert command(g, M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50_000).result == 0
    arrivals = []
    for _ in range(21):
        assert g.wait("GLOBAL_POSITION_INT", 5) is not None
        arrivals.append(time.monotonic())
    # 20 Hz is 50 ms apart, the default 5 Hz 200 ms. A loaded machine stalls the sender or
    # this reader now and then, which stretches some gaps or bunches others: the median
    # holds where a count over a fixed second did not.
    assert statistics.median(np.diff(arrivals)) < 0.12
    assert command(g, M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, -1).result == 0
    # Every GLOBAL_POSITION_INT sent before the ACK arrived before it. After it, two
    # HEARTBEATs (1 Hz, so over a second of streaming) come with none in between.
    seen: list[str] = []
    while seen.count("HEARTBEAT") < 2:
        m = g.wait(["HEARTBEAT", "GLOBAL_POSITION_INT"], 10)
        assert m is not None, f"the stream stopped altogether after {seen}"
        seen.append(m.get_type())
    assert "GLOBAL_POSITION_INT" not in seen


def test_telemetry_set(sim):
    v, g = sim
    want = {"GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE", "SYS_STATUS", "MISSION_CURRENT",
            "EXTENDED_SYS_STATE", "HOME_POSITION", "VFR_HUD", "HEARTBEAT"}
    seen = {}
    deadline = time.monotonic() + 4
    while time.monotonic() < deadline and set(seen) != want:
        m = g.wait(list(want), 0.5)
        if m is not None:
            seen[m.get_type()] = m
    assert set(seen) == want
    gps = seen["GPS_RAW_INT"]
    assert gps.fix_type == 3 and gps.satellites_visible >= 6
    assert gps.lat == 520000000 and gps.lon == 40000000
    pos = seen["GLOBAL_POSITION_INT"]
    assert pos.relative_alt == 0 and pos.alt == 10000
    sys_status = seen["SYS_STATUS"]
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert 0 < sys_status.battery_remaining <= 100
    assert seen["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_parameters(sim):
    v, g = sim
    g.mav.param_request_list_send(1, 1)
    got = {}
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        m = g.wait("PARAM_VALUE", 0.3)
        if m is None:
            break
        got[m.param_id] = m
    assert len(got) == len(v.params) and len(got) >= 15
    assert {m.param_count for m in got.values()} == {len(v.params)}
    assert sorted(m.param_index for m in got.values()) == list(range(len(v.params)))
    assert got["WPNAV_SPEED"].param_value == 500.0
    assert got["SYSID_THISMAV"].param_type == M.MAV_PARAM_TYPE_INT16
    g.mav.param_set_send(1, 1, b"WPNAV_SPEED", 750.0, M.MAV_PARAM_TYPE_REAL32)
    m = g.wait("PARAM_VALUE", 2, cond=lambda m: m.param_id == "WPNAV_SPEED")
    assert m.param_value == 750.0 and v.params.get("WPNAV_SPEED") == 750.0
    g.mav.param_set_send(1, 1, b"WPNAV_SPEED", 1e9, M.MAV_PARAM_TYPE_REAL32)  # out of range
    m = g.wait("PARAM_VALUE", 2, cond=lambda m: m.param_id == "WPNAV_SPEED")
    assert m.param_value == 750.0
    g.mav.param_request_read_send(1, 1, b"", 3)
    m = g.wait("PARAM_VALUE", 2)
    assert m.param_index == 3
    g.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
    assert g.wait("PARAM_VALUE", 2).param_value == 1500.0


def test_mavftp_is_refused_politely(sim):
    v, g = sim
    path = b"@PARAM/param.pck"
    payload = struct.pack("<HBBBBBBI", 7, 0, 4, len(path), 0, 0, 0, 0) + path
    g.mav.file_transfer_protocol_send(0, 1, 1, list(payload.ljust(251, b"\0")))
    m = g.wait("FILE_TRANSFER_PROTOCOL", 3)
    seq, _, opcode, size, req_opcode = struct.unpack_from("<HBBBB", bytes(m.payload))
    assert (seq, opcode, size, req_opcode) == (8, 129, 1, 4)  # NAK to OpenFileRO
    assert bytes(m.payload)[12] == 10  # FileNotFound: MAVProxy falls back to PARAM_* messages
    g.mav.file_transfer_protocol_send(0, 1, 1, list(struct.pack("<HBB", 9, 0, 2).ljust(251, b"\0")))
    m = g.wait("FILE_TRANSFER_PROTOCOL", 3)
    assert bytes(m.payload)[3] == 128  # ResetSessions: ACK


def test_adsb_vehicle_is_consumed_as_ardupilot_does():
    v = vehicle(params={"ADSB_LIST_RADIUS": 5000, "ADSB_ICAO_ID": 0x4CA7F1})
    g = Gcs(f"tcp:{v.address[0]}:{v.address[1]}")
    flags = (M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE | M.ADSB_FLAGS_VALID_HEADING
             | M.ADSB_FLAGS_VALID_VELOCITY | M.ADSB_FLAGS_VALID_CALLSIGN)

    def adsb(icao: int, dlat: float, flags: int = flags, tslc: int = 1, alt_mm: int = 350_000,
             lon_e7: int = round(HOME[1] * 1e7)) -> None:
        g.mav.adsb_vehicle_send(icao, round((HOME[0] + dlat) * 1e7), lon_e7, 1, alt_mm, 9000,
                                5000, -250, b"KLM123", 3, tslc, flags, 1200)

    def settled() -> None:
        command(g, 31000)  # a round trip: everything sent before it has been handled

    try:
        g.wait("HEARTBEAT", 5)
        adsb(0x484848, 0.01)
        settled()
        assert v.traffic == {} and v.adsb_in.dropped["ADSB_TYPE"] == 1  # off by default
        g.mav.param_set_send(1, 1, b"ADSB_TYPE", 1, M.MAV_PARAM_TYPE_INT8)
        g.wait("PARAM_VALUE", 2)
        adsb(0x484848, 0.01)  # 1.1 km north
        adsb(0x777777, 0.1)  # 11 km: outside ADSB_LIST_RADIUS
        adsb(0x4CA7F1, 0.0)  # our own ICAO
        adsb(0x121212, 0.002, flags=M.ADSB_FLAGS_VALID_HEADING)  # no position flag
        adsb(0x131313, 0.002, tslc=6)  # its last update is over 5 s old
        adsb(0x1141414, 0.002)  # not a 24-bit address
        adsb(0x151515, -HOME[0], lon_e7=0)  # lat/lon 0/0: "no position" to ArduPilot
        adsb(0x161616, 0.002, flags=M.ADSB_FLAGS_VALID_ALTITUDE)  # ArduPilot passes this one
        settled()
        t = v.traffic
        assert set(t) == {0x484848, 0x161616}
        kept = t[0x484848]
        assert kept.callsign == "KLM123" and kept.altitude_m == 350.0 and kept.heading_deg == 90
        assert kept.hor_velocity_m_s == 50.0 and kept.ver_velocity_m_s == -2.5
        assert kept.distance_m == pytest.approx(1112, abs=5)
        assert v.adsb_in.dropped["outside ADSB_LIST_RADIUS"] == 1
        assert v.adsb_in.dropped["own ICAO"] == 1 and v.adsb_in.dropped["no position flags"] == 1
        assert v.adsb_in.dropped["tslc over 5 s"] == 1
        assert v.adsb_in.dropped["address over 24 bits"] == 1
        assert v.adsb_in.dropped["zero position"] == 1
        adsb(0x161616, 0.5)  # 55 km away now: removed from the list, not just ignored
        settled()
        assert set(v.traffic) == {0x484848}
        v.adsb_in.timeout_s = 0.2
        wait_until(lambda: v.traffic == {}, 10, "stale entries to age out")
    finally:
        g.close()
        v.stop()


def test_messages_for_another_system_are_ignored(sim):
    v, g = sim
    g.mav.command_long_send(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert g.wait("COMMAND_ACK", 0.7) is None
    assert not v.state.armed


# ---- transports ----------------------------------------------------------------------------


def test_udpin_and_udpout():
    v = vehicle("udpin:127.0.0.1:0")
    g = Gcs(f"udpout:127.0.0.1:{v.address[1]}")
    try:
        g.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert g.wait("HEARTBEAT", 5, cond=lambda m: m.get_srcComponent() == 1) is not None
        assert upload(g, items_for(v))[0].type == 0
    finally:
        g.close()
        v.stop()
    listener = Gcs("udpin:127.0.0.1:0")
    port = listener.c.port.getsockname()[1]
    v = vehicle(f"udpout:127.0.0.1:{port}")
    try:
        assert listener.wait("HEARTBEAT", 5) is not None
        assert upload(listener, items_for(v))[0].type == 0
    finally:
        listener.close()
        v.stop()


def test_tcp_serves_several_clients_and_reconnects():
    v = vehicle()
    try:
        url = f"tcp:{v.address[0]}:{v.address[1]}"
        a, b = Gcs(url), Gcs(url, sysid=254)
        assert a.wait("HEARTBEAT", 5) and b.wait("HEARTBEAT", 5)
        a.close()
        assert b.wait("HEARTBEAT", 3) is not None
        c = Gcs(url, sysid=253)
        assert c.wait("HEARTBEAT", 5) is not None
        assert upload(c, items_for(v))[0].type == 0
        b.close()
        c.close()
    finally:
        v.stop()


def test_a_client_that_stops_reading_is_dropped_not_waited_for(sim):
    v, g = sim
    stuck = socket.socket()
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.connect(v.address)
    enc = M.MAVLink(None, srcSystem=250, srcComponent=190)
    flood = enc.param_request_list_encode(1, 1).pack(enc) * 50
    t0, w0 = v.state.t_s, time.monotonic()
    try:
        for _ in range(40):  # ~2000 requests, ~1.5 MB of PARAM_VALUE it never reads
            try:
                stuck.sendall(flood)
            except OSError:  # reset: the vehicle has already dropped us
                break
            time.sleep(0.01)
        # A vehicle that waited on the stuck socket would never get to drop it.
        v.wait_until(lambda s: v._transport.peer_count == 1, 10)
        t1, w1 = v.state.t_s, time.monotonic()
    finally:
        stuck.close()
    assert g.wait("HEARTBEAT", 3) is not None  # the reading client never noticed
    # And its clock ran on meanwhile, at a good part of the speed-up (20): a loaded machine
    # slows the loop (a tick is capped at 0.5 s), so only a stall comes near 0.
    assert (t1 - t0) / (w1 - w0) > 2.0


def test_replies_go_to_the_asking_client_only():
    v = vehicle()
    try:
        url = f"tcp:{v.address[0]}:{v.address[1]}"
        a, b = Gcs(url), Gcs(url, sysid=254)
        assert a.wait("HEARTBEAT", 5) and b.wait("HEARTBEAT", 5)
        a.mav.param_request_list_send(1, 1)
        assert a.wait("PARAM_VALUE", 2) is not None
        assert upload(a, items_for(v))[0].type == 0
        assert command(a, 31000).result == M.MAV_RESULT_UNSUPPORTED
        # b saw none of that conversation, but it still gets the telemetry...
        assert b.wait(["PARAM_VALUE", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK",
                       "COMMAND_ACK"], 0.5) is None
        assert b.wait("GLOBAL_POSITION_INT", 2) is not None
        # ...and a parameter change, which every ground station should see.
        a.mav.param_set_send(1, 1, b"WPNAV_SPEED", 650.0, M.MAV_PARAM_TYPE_REAL32)
        m = b.wait("PARAM_VALUE", 2)
        assert m is not None and m.param_id == "WPNAV_SPEED" and m.param_value == 650.0
        a.close()
        b.close()
    finally:
        v.stop()


def test_garbage_on_the_line_is_survived(sim):
    v, g = sim
    raw = socket.create_connection(v.address)
    raw.sendall(os.urandom(4096) + b"\xfd\x09\x00" + os.urandom(300))
    raw.close()
    assert g.wait("HEARTBEAT", 3) is not None
    assert command(g, 31000).result == M.MAV_RESULT_UNSUPPORTED


# ---- constructor and CLI -------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"home_lat_deg": 91.0}, "lat_deg"),
        ({"home_lon_deg": float("nan")}, "lon_deg"),
        ({"home_alt_m": 1e6}, "alt_m"),
        ({"speedup": 0.0}, "speedup"),
        ({"flavor": "inav"}, "flavor"),
        ({"speed_m_s": 100.0}, "speed_m_s"),
        ({"listen": "tcp:127.0.0.1:5760"}, "tcpin"),
        ({"listen": "udpin:127.0.0.1:notaport"}, "port"),
    ],
)
def test_constructor_refuses_bad_input(kw, match):
    args = {"listen": "tcpin:127.0.0.1:0", "home_lat_deg": 52.0, "home_lon_deg": 4.0}
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        SimVehicle(**args)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--listen", "serial:/dev/ttyS0"], "listen"),
        (["--home-lat-deg", "95", "--home-lon-deg", "4"], "home-lat-deg"),
        (["--home-lat-deg", "52"], "go together"),
        (["--home-lat-deg", "52", "--home-lon-deg", "nan"], "home-lon-deg"),
        (["--param", "WPNAV_SPEED"], "NAME=VALUE"),
        (["--param", "NO_SUCH=1"], "NO_SUCH"),
        (["--param", "WPNAV_SPEED=fast"], "not a number"),
        (["--speedup", "-3"], "speedup"),
        (["--mission", "/nonexistent/m.txt"], "cannot read"),
        (["--adsb-out", "beast:/tmp/x"], "sink"),
        (["--adsb-out", "avr:-", "--icao", "XYZ"], "icao"),
    ],
)
def test_cli_bad_input_exits_2(argv, match, capsys):
    assert main(["sim-vehicle", "--listen", "tcpin:127.0.0.1:0", *argv]) == 2
    assert match in capsys.readouterr().err


def test_cli_refuses_a_bad_mission_file(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t52\t4\t10\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t95.0\t4\t20\t1\n")
    assert main(["sim-vehicle", "--listen", "tcpin:127.0.0.1:0", "--mission", str(bad)]) == 2
    assert "item 1 refused" in capsys.readouterr().err
    bad.write_text("not a mission\n")
    assert main(["sim-vehicle", "--listen", "tcpin:127.0.0.1:0", "--mission", str(bad)]) == 2
    assert "QGC WPL 110" in capsys.readouterr().err


def test_cli_runs_serves_and_stops_on_sigterm(tmp_path):
    avr = tmp_path / "own.avr"
    wpl = tmp_path / "m.txt"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t52\t4\t10\t1\n"
                   "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t15\t1\n")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "rpi.cli", "sim-vehicle", "--listen", f"tcpin:127.0.0.1:{port}",
         "--speedup", "10", "--home-lat-deg", "52", "--home-lon-deg", "4", "--status-s", "0.5",
         "--param", "WPNAV_SPEED=900", "--adsb-out", f"avr:{avr}", "--icao", "4CA7F1",
         "--mission", str(wpl)],
        stderr=subprocess.PIPE, text=True,
    )
    try:
        g = None
        deadline = time.monotonic() + 20
        while g is None and time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                g = Gcs(f"tcp:127.0.0.1:{port}")
            except OSError:
                time.sleep(0.1)
        assert g is not None, "sim-vehicle never listened"
        assert g.wait("HEARTBEAT", 10) is not None
        g.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
        assert g.wait("PARAM_VALUE", 3).param_value == 900.0
        got = download(g)
        assert [m.command for m in got] == [16, 22] and got[1].z == 15.0  # --mission loaded
        g.close()
        time.sleep(0.6)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0
    assert "sim-vehicle: ardupilot quadrotor sysid 1" in err
    assert "STABILIZE" in err  # a status line
    lines = avr.read_text().splitlines()
    assert lines and all(line.startswith("*8D4CA7F1") for line in lines)  # DF17 from our ICAO
