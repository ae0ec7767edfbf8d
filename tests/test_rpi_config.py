"""The service configuration: the example loads, and every bad field is named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rpi.cli import main
from rpi.config import (
    AirspaceConfig,
    BridgeConfig,
    BroadcastConfig,
    ConfigError,
    MavlinkConfig,
    MissionConfig,
    ObstaclesConfig,
    OutputsConfig,
    OwnshipConfig,
    RadioConfig,
    StatusConfig,
    load_config,
    parse_config,
)
from rpi.view import TrafficPolicy

EXAMPLE = Path(__file__).resolve().parents[1] / "rpi" / "bridge.example.toml"

GOOD = {
    "airspace": {"origin_lat_deg": 52.0, "origin_lon_deg": 4.0},
    "ownship": {"icao": "A1B2C3", "callsign": "UAV1"},
}


def _with(**sections):
    doc = json.loads(json.dumps(GOOD))
    for name, tab in sections.items():
        doc.setdefault(name, {}).update(tab)
    return doc


def _errors(doc, base=None):
    with pytest.raises(ConfigError) as e:
        parse_config(doc, base=base)
    return e.value.errors


def test_example_config_loads_with_its_documented_values():
    cfg = load_config(EXAMPLE)
    assert cfg.airspace.size_m == (1000.0, 1000.0, 250.0)
    assert cfg.airspace.cells == (5, 5, 5)
    assert cfg.radio.source == "rtlsdr" and cfg.radio.gain_db is None
    assert cfg.mavlink.connection == "serial:/dev/serial0:921600"
    assert cfg.ownship.icao == 0xA1B2C3
    # The default ADS-B OUT sink stays off the air.
    assert cfg.ownship.sink == "avr-file"
    assert (cfg.outputs.avr_port, cfg.outputs.beast_port, cfg.outputs.sbs_port) == (
        30002, 30005, 30003)


def test_minimal_config_takes_defaults():
    cfg = parse_config(GOOD)
    assert cfg.mission.goal_m == (750.0, 900.0, 80.0)
    assert cfg.radio.rate_hz == 2_400_000.0
    assert cfg.radio.workers is None  # every available core
    assert parse_config(_with(radio={"workers": 3})).radio.workers == 3


@pytest.mark.parametrize(
    ("sections", "field"),
    [
        ({"airspace": {"origin_lat_deg": 91.0}}, "airspace.origin_lat_deg"),
        ({"airspace": {"origin_lon_deg": "4E"}}, "airspace.origin_lon_deg"),
        ({"airspace": {"cells": [5, 0, 5]}}, "airspace.cells"),
        ({"airspace": {"size_m": [1000, 1000]}}, "airspace.size_m"),
        ({"radio": {"source": "hackrf"}}, "radio.source"),
        ({"radio": {"gain_db": "loud"}}, "radio.gain_db"),
        ({"radio": {"rate_hz": 1_000_000}}, "radio.rate_hz"),
        ({"radio": {"format": "u16"}}, "radio.format"),
        ({"radio": {"source": "file"}}, "radio.file"),
        ({"radio": {"device": -1}}, "radio.device"),
        ({"radio": {"workers": 0}}, "radio.workers"),
        ({"radio": {"workers": 2.5}}, "radio.workers"),
        ({"mavlink": {"connection": "COM-nonsense"}}, "mavlink.connection"),
        ({"mavlink": {"mission_frame": "local"}}, "mavlink.mission_frame"),
        ({"outputs": {"avr_port": 70000}}, "outputs.avr_port"),
        ({"outputs": {"sbs_port": 30002}}, "outputs.sbs_port"),
        ({"ownship": {"icao": "XYZ123"}}, "ownship.icao"),
        ({"ownship": {"icao": "1234567"}}, "ownship.icao"),
        ({"ownship": {"callsign": "uav_1"}}, "ownship.callsign"),
        ({"ownship": {"sink": "antenna"}}, "ownship.sink"),
        ({"ownship": {"emitter": "B8"}}, "ownship.emitter"),
        ({"mavlink": {"forward_radius_m": -5}}, "mavlink.forward_radius_m"),
        ({"traffic": {"uav_obstacles": "no"}}, "traffic.uav_obstacles"),
        ({"ownship": {"sink": "stdout", "latency_s": 0.0}}, "ownship.latency_s"),
        ({"mission": {"goal_m": [750, 900, 400]}}, "mission.goal_m"),
        ({"mission": {"end": "crash"}}, "mission.end"),
        ({"mission": {"check_updates": "never"}}, "mission.check_updates"),
        ({"traffic": {"lookahead_s": -1}}, "traffic.lookahead_s"),
        ({"broadcast": {"listen": "tcp:1.2.3.4"}}, "broadcast.listen"),
        ({"planner": {"k1": "big"}}, "planner.k1"),
        ({"planner": {"no_such": 1}}, "planner.no_such"),
        ({"radio": {"gian_db": 40}}, "radio.gian_db"),
    ],
)
def test_each_bad_field_is_named(sections, field):
    errs = _errors(_with(**sections))
    assert any(e.startswith(field + ":") for e in errs), errs


def test_missing_required_fields_are_all_reported_at_once():
    errs = _errors({"radio": {"source": "nope"}})
    fields = {e.split(":")[0] for e in errs}
    assert {"airspace", "ownship.icao", "radio.source"} <= fields or {
        "airspace.origin_lat_deg", "airspace.origin_lon_deg", "ownship.icao",
        "radio.source"} <= fields, errs


def test_obstacles_file_must_exist_relative_to_the_config(tmp_path):
    errs = _errors(_with(obstacles={"file": "nothere.geojson"}), base=tmp_path)
    assert any(e.startswith("obstacles.file:") and "nothere" in e for e in errs)
    (tmp_path / "b.json").write_text('{"static_obstacles": []}')
    cfg = parse_config(_with(obstacles={"file": "b.json"}), base=tmp_path)
    assert cfg.obstacles.file == tmp_path / "b.json"


def test_toml_syntax_error_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[airspace\norigin_lat_deg = 1\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert "bad.toml" in str(e.value) and "TOML" in str(e.value)


def test_cli_bad_config_exits_2_naming_the_field_without_traceback(tmp_path, capsys):
    p = tmp_path / "bridge.toml"
    p.write_text('[airspace]\norigin_lat_deg = 52.0\norigin_lon_deg = 4.0\n'
                 '[ownship]\nicao = "A1B2C3"\n[radio]\ngain_db = "loud"\n')
    assert main(["run", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert "radio.gain_db" in err and "Traceback" not in err


def test_cli_missing_config_file_exits_2(tmp_path, capsys):
    assert main(["run", "--config", str(tmp_path / "none.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_an_absent_setting_takes_the_dataclass_default():
    """The defaults are written once, in the dataclasses: a config naming only what is
    required parses to them."""
    cfg = parse_config({"airspace": {"origin_lat_deg": 52.0, "origin_lon_deg": 4.0},
                        "ownship": {"icao": "A1B2C3"}})
    assert cfg.airspace == AirspaceConfig(origin_lat_deg=52.0, origin_lon_deg=4.0)
    assert cfg.ownship == OwnshipConfig(icao=0xA1B2C3)
    assert (cfg.obstacles, cfg.radio, cfg.mavlink, cfg.outputs, cfg.mission, cfg.traffic,
            cfg.broadcast, cfg.status) == (
        ObstaclesConfig(), RadioConfig(), MavlinkConfig(), OutputsConfig(), MissionConfig(),
        TrafficPolicy(), BroadcastConfig(), StatusConfig())
    assert cfg.seed == BridgeConfig(airspace=cfg.airspace).seed
