"""Own-ship ADS-B OUT through each sink, read back by our decoder and network clients; and a
network (AVR) feed as the service's ADS-B IN source."""

from __future__ import annotations

import threading
import time

import numpy as np
import pyModeS
from helpers import free_port, wait_until

from adsb.decode.pipeline import decode_iq
from adsb.decode.sources import file_chunks
from adsb.encode.ppm import from_bytes, to_bytes
from adsb.net.client import beast_frames
from adsb.types import OwnState
from rpi.config import OwnshipConfig, parse_config
from rpi.ownship import OwnshipOut
from rpi.scenario import DEMO_ORIGIN
from rpi.service import Service

ICAO = 0xA1B2C3


def _states(n: int = 15, dt: float = 0.2, t0: float = 0.0) -> list[OwnState]:
    return [OwnState(icao=ICAO, t_s=t0 + i * dt, lat_deg=52.356 + i * 1e-5, lon_deg=4.952,
                     alt_ft=300.0, gs_kt=20.0, track_deg=0.0, vr_fpm=0.0, callsign="UAV001")
            for i in range(n)]


def _feed(out: OwnshipOut, states: list[OwnState], pace_s: float = 0.0) -> None:
    for s in states:
        out.update(s)
        if pace_s:
            time.sleep(pace_s)


def _check(hexes: list[str], at_least: int) -> None:
    assert len(hexes) >= at_least
    msgs = [pyModeS.decode(h) for h in hexes]
    assert all(m["icao"] == f"{ICAO:06X}" and m["df"] == 18 and m["crc_valid"] for m in msgs)


def test_iq_file_sink_is_heard_by_our_decoder(tmp_path):
    path = tmp_path / "own.cu8"
    out = OwnshipOut(OwnshipConfig(icao=ICAO, sink="iq-file", path=path, format="cu8",
                                   rate_hz=2_400_000.0), np.random.default_rng(1)).start()
    _feed(out, _states())
    out.stop()
    frames = list(decode_iq(file_chunks(path), 2_400_000.0, "cu8"))
    _check([f.hex for f in frames], 8)
    assert out.stats.frames == len(frames)  # every scheduled frame demodulated back


def test_iq_file_sink_is_sample_continuous_from_the_first_state(tmp_path):
    from adsb.encode.config import EncoderConfig
    from adsb.encode.schedule import schedule

    path = tmp_path / "own.cs8"
    rate = 2_400_000.0
    states = _states(15, 0.2, t0=5.0)
    out = OwnshipOut(OwnshipConfig(icao=ICAO, sink="iq-file", path=path, format="cs8",
                                   rate_hz=rate), np.random.default_rng(2)).start()
    _feed(out, states)  # as fast as they come: the file is written as fast as it can be
    out.stop()
    # The same schedule: the ownship's emitter category set (B, a UAV) in its identification.
    config = EncoderConfig(emitter_set=OwnshipConfig().emitter[0])
    sent = list(schedule(states, np.random.default_rng(2), df=18, config=config))
    n = path.stat().st_size // 2
    t0 = states[0].t_s - 1e-3  # sample 0, just before the first state
    # Every sample from there to the end of the last burst: the file is continuous in time.
    assert abs(n - (sent[-1].t_s + 120e-6 + 300e-6 - t0) * rate) < 0.01 * rate
    got = {}
    x = from_bytes(path.read_bytes(), "cs8")
    noise = np.random.default_rng(0).standard_normal(2 * len(x), dtype=np.float32)
    heard = (x + noise.view(np.complex64) * 0.01).astype(np.complex64)
    for f in decode_iq([to_bytes(heard, "cs8")], rate, "cs8"):
        got.setdefault(f.hex.upper(), []).append(f.t_s)
    assert sum(map(len, got.values())) == len(sent)
    for f in sent:  # each burst at its scheduled offset from sample 0
        assert min(abs(t - (f.t_s - t0)) for t in got[f.data.hex().upper()]) < 1e-6


def test_tcp_beast_sink_serves_a_beast_client():
    port = free_port()
    out = OwnshipOut(OwnshipConfig(icao=ICAO, sink="tcp-beast", path=None, port=port),
                     np.random.default_rng(3)).start()
    got: list[str] = []
    client = beast_frames("127.0.0.1", port, reconnect=False)

    def read() -> None:
        for f in client:
            got.append(f.hex)
            if len(got) >= 6:
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    # Frames published before the client is accepted go to nobody: wait for the accept.
    wait_until(lambda: out._server.stats()["clients"]["beast"] == 1, 30, "the Beast client")
    _feed(out, _states(40, 0.2, 0.0), pace_s=0.02)
    t.join(timeout=30)
    client.close()
    out.stop()
    _check(got, 6)


def test_bad_state_is_refused_and_counted_not_fatal(tmp_path):
    path = tmp_path / "own.avr"
    out = OwnshipOut(OwnshipConfig(icao=ICAO, sink="avr-file", path=path),
                     np.random.default_rng(4)).start()
    bad = OwnState(icao=ICAO, t_s=0.0, lat_deg=52.0, lon_deg=4.0, alt_ft=300.0,
                   callsign="bad_call")
    out.update(bad)
    _feed(out, _states(10, 0.2, 0.1))
    out.stop()
    assert out.stats.rejected == 1 and "callsign" in (out.stats.last_error or "")
    _check([ln.strip("*;") for ln in path.read_text().split()], 4)


def test_avr_network_feed_drives_the_service_traffic_table(tmp_path):
    # Our own ADS-B OUT on a TCP AVR port plays the existing feeder (dump1090 port 30002).
    feeder_port = free_port()
    feeder = OwnshipOut(OwnshipConfig(icao=0x4840D6, sink="tcp-avr", path=None,
                                      port=feeder_port), np.random.default_rng(5)).start()
    doc = {
        "airspace": {"origin_lat_deg": DEMO_ORIGIN.lat_deg,
                     "origin_lon_deg": DEMO_ORIGIN.lon_deg},
        "radio": {"source": "avr", "host": "127.0.0.1", "port": feeder_port},
        "mavlink": {"connection": f"tcp:127.0.0.1:{free_port()}", "timeout_s": 1.0},
        "outputs": {"avr_port": 0, "beast_port": 0, "sbs_port": 0, "json_port": 0},
        "ownship": {"icao": "A1B2C3", "sink": "none"},
        "status": {"interval_s": 10.0},
    }
    svc = Service(parse_config(doc), tty=False)
    svc.start()
    run = threading.Thread(target=svc.run, daemon=True)
    run.start()
    try:
        # The service's AVR client connects on its own time: wait for it, or what the
        # feeder publishes first goes to nobody.
        wait_until(lambda: feeder._server.stats()["clients"]["avr"] == 1, 30, "the AVR client")
        states = [OwnState(icao=0x4840D6, t_s=i * 0.2, lat_deg=52.3565, lon_deg=4.9530,
                           alt_ft=300.0, gs_kt=60.0, track_deg=95.0, callsign="PHPOL1")
                  for i in range(40)]
        for s in states:
            feeder.update(s)
            time.sleep(0.03)

        def heard() -> bool:
            ac = svc.table.get(0x4840D6)
            return ac is not None and ac.callsign == "PHPOL1" and ac.lat_deg is not None

        wait_until(heard, 30, "the feeder's aircraft in the traffic table")
        ac = svc.table.get(0x4840D6)
        assert ac is not None and ac.callsign == "PHPOL1"
        assert abs(ac.lat_deg - 52.3565) < 1e-4 and abs(ac.lon_deg - 4.9530) < 1e-4
        assert svc.health.radio == "ok"
        # No autopilot on that port: the service says so and keeps going.
        assert svc.health.link in ("cannot open - retrying", "down")
    finally:
        svc.stop()
        run.join(timeout=10)
        feeder.stop()


def test_identification_says_uav_by_default_and_the_configured_category_otherwise():
    from dataclasses import replace

    def category(cfg: OwnshipConfig, code: int) -> tuple[int, int]:
        got: list = []
        out = OwnshipOut(cfg, np.random.default_rng(4), on_frame=got.append).start()
        _feed(out, [replace(s, category=code) for s in _states(40, 0.25)])
        out.stop()
        msgs = [pyModeS.decode(f.data.hex()) for f in got]
        idents = [m for m in msgs if 1 <= m.get("typecode", 0) <= 4]
        assert idents, "no identification frame in 10 s"
        return idents[0]["typecode"], idents[0]["category"]

    assert category(OwnshipConfig(icao=ICAO, sink="none"), 6) == (3, 6)  # TC 3 = set B: B6
    assert category(OwnshipConfig(icao=ICAO, sink="none", emitter="A1"), 1) == (4, 1)
