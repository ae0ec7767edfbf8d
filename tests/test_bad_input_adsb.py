"""Bad ADS-B IN/OUT input: rates, chunk sizes, output paths, signals and other programs'
frames; each fails cleanly before work (exit 2, one line naming the field, nothing left)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from badinput import REPO, fails_cleanly, no_temp_files, run_limited, serve_once

from adsb.crc import parity
from adsb.limits import MAX_CHUNK_SAMPLES, MAX_RATE_HZ, RTLSDR_MAX_RATE_HZ
from adsb.net.beast import format_beast
from adsb.types import Frame

STATE = ["encode", "--icao", "40621D", "--lat-deg", "52.25", "--lon-deg", "3.92",
         "--alt-ft", "1000"]


@pytest.mark.parametrize(("extra", "field"), [
    (["--rate-hz", "1e12"], "rate_hz"),
    (["--rate-hz", "nan"], "rate_hz"),
    (["--rate-hz", "inf"], "rate_hz"),
    (["--repeat", "100000000"], "repeat"),
    (["--repeat", "1000000", "--gap-us", "10000000"], "repeat"),  # 74,506 GiB of cu8
    (["--gap-us", "inf"], "gap_us"),
    (["--noise-rms", "inf"], "noise_rms"),
    (["--seed", "-1"], "seed"),
])
def test_encode_iq_limits(tmp_path, capsys, extra, field) -> None:
    line = fails_cleanly(capsys, [*STATE, "--iq", str(tmp_path / "e.cu8"), *extra], field)
    if field == "rate_hz":
        assert f"{MAX_RATE_HZ:.0f}" in line
    assert list(tmp_path.iterdir()) == []


def test_encode_output_paths_are_checked_first(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dir").mkdir()
    assert "directory" in fails_cleanly(capsys, [*STATE, "--iq", "dir"], "iq")
    assert "directory" in fails_cleanly(capsys, [*STATE, "--iq", "dir/"], "iq")
    assert "does not exist" in fails_cleanly(capsys, [*STATE, "--iq", "nodir/x.cu8"], "iq")
    # A name over NAME_MAX: stat itself refuses it (found by tests/test_fuzz_inputs.py).
    assert "too long" in fails_cleanly(capsys, [*STATE, "--iq", "1" * 400], "iq")
    track = tmp_path / "t.csv"
    track.write_text("t_s,icao,lat_deg,lon_deg,alt_ft\n0,40621D,52,4,1000\n")
    fails_cleanly(capsys, ["encode", "--track", str(track), "--out", "nodir/x.csv"], "out")
    no_temp_files(tmp_path, tmp_path / "dir")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "t.csv"]


def bound_by_file_modes(argv: list[str]) -> list[str]:
    """argv as a process that file modes bind: root writes anywhere through CAP_DAC_OVERRIDE
    (and reads through CAP_DAC_READ_SEARCH), so as root it runs under util-linux's setpriv
    (make apt-test) with both dropped; what it owns it still reads, by the owner's bits."""
    if os.geteuid() != 0:
        return argv
    caps = "-dac_override,-dac_read_search"
    return ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}", "--", *argv]


def test_encode_into_a_folder_without_permission(tmp_path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    argv = [sys.executable, "-m", "rpi.cli", *STATE, "--iq", str(ro / "x.cu8")]
    p = subprocess.run(bound_by_file_modes(argv), capture_output=True, text=True, timeout=120,
                       cwd=REPO)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and p.stdout == "", (p.returncode, p.stdout, p.stderr)
    assert len(lines) == 1 and "iq" in lines[0] and "permission" in lines[0], p.stderr
    assert list(ro.iterdir()) == []


@pytest.mark.parametrize(("rows", "field"), [
    ("0,40621D,52,4,1000\n1e300,40621D,52,4,1000\n", "t_s"),  # looped forever
    ("1e300,40621D,52,4,1000\n1e300,40621D,52,4,1000\n", "t_s"),  # t + dt == t
    ("0,40621D,52,4,1000\n200000,40621D,52,4,1000\n", "t_s"),  # over a day of track
])
def test_track_times_are_bounded(tmp_path, capsys, rows, field) -> None:
    track = tmp_path / "t.csv"
    track.write_text("t_s,icao,lat_deg,lon_deg,alt_ft\n" + rows)
    fails_cleanly(capsys, ["encode", "--track", str(track), "--iq", str(tmp_path / "x.cu8")],
                  field)
    no_temp_files(tmp_path)
    assert not (tmp_path / "x.cu8").exists()


def test_csv_that_is_binary_or_has_a_huge_field(tmp_path, capsys) -> None:
    b = tmp_path / "b.csv"
    b.write_bytes(bytes(range(128, 256)) * 20)
    assert "UTF-8" in fails_cleanly(capsys, ["encode", "--states", str(b)], "file")
    big = tmp_path / "big.csv"
    big.write_text("icao,lat_deg,lon_deg,alt_ft\n40621D," + "1" * 200_000 + ",4,100\n")
    # stdout is a stream (rows before a bad one are out already); --out is all or nothing.
    fails_cleanly(capsys, ["encode", "--states", str(big), "--out", str(tmp_path / "o.csv")],
                  "file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.csv", "big.csv"]


def _wait_for(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_write_leaves_no_temp_file(tmp_path, sig) -> None:
    """The issue's killed encode left a hidden 48 MB .part file: SIGINT and SIGTERM now
    unwind, and the temp file beside the target goes with them."""
    out = tmp_path / "e.cu8"
    argv = [*STATE, "--iq", str(out), "--repeat", "500000", "--gap-us", "1000"]
    proc = subprocess.Popen([sys.executable, "-m", "rpi.cli", *argv], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: any(p.name.endswith(".part") for p in tmp_path.iterdir()), 60)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig or (sig == signal.SIGINT and proc.returncode == 130)
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("argv", "field"), [
    (["--ifile", "x", "--rate-hz", "2e6", "--chunk-samples", "100000000000"], "--chunk-samples"),
    (["--ifile", "x", "--rate-hz", "2e6", "--chunk-samples", "0"], "--chunk-samples"),
    (["--ifile", "x", "--rate-hz", "2e6", "--stats-every", "nan"], "--stats-every"),
    (["--ifile", "x", "--rate-hz", "1e12"], "--rate-hz"),
    (["--ifile", "x", "--rate-hz", "inf"], "--rate-hz"),
    (["--rtlsdr", "--rate-hz", "5e6"], "--rate-hz"),
    (["--rtlsdr", "--ppm", "99999"], "--ppm"),
    (["--rtlsdr", "--device", "-1"], "--device"),
    (["--net-beast", "127.0.0.1:99999"], "--net-beast"),
])
def test_decode_limits(capsys, argv, field) -> None:
    line = fails_cleanly(capsys, ["decode", *argv], field)
    if field == "--chunk-samples":
        assert str(MAX_CHUNK_SAMPLES) in line
    if argv[0] == "--rtlsdr" and field == "--rate-hz":
        assert f"{RTLSDR_MAX_RATE_HZ:.0f}" in line


def _good_df17() -> bytes:
    body = bytes.fromhex("8D4D2023587F345E35837E")
    return body + parity(body).to_bytes(3, "big")


def _feed(capsys, kind: str, payload: bytes) -> tuple[list[str], str]:
    srv, t = serve_once(payload)
    try:
        rc = main_decode([f"--net-{kind}", f"127.0.0.1:{srv.getsockname()[1]}", "--net-once"])
    finally:
        srv.close()
        t.join(5)
    out, err = capsys.readouterr()
    assert rc == 0
    return out.splitlines(), err


def main_decode(argv: list[str]) -> int:
    from rpi.cli import main

    return main(["decode", *argv])


def test_beast_feed_of_random_bytes_prints_only_frames_that_pass_crc(capsys) -> None:
    """The issue: 66 `*HEX;` lines from random bytes, none passing CRC. Now only the one
    real frame among them gets through; the rest are counted as crc errors."""
    noise = np.random.default_rng(16).integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    good = Frame(_good_df17(), 1, 0.0, -10.0)
    lines, err = _feed(capsys, "beast", noise + format_beast(good) + noise[:5000])
    assert lines == [f"*{_good_df17().hex().upper()};"]
    assert "crc=" in err


def test_avr_feed_frames_are_crc_checked(capsys) -> None:
    bad = bytearray(_good_df17())
    bad[5] ^= 0x10  # one bit off: a feeder sends what it repaired, so this is noise
    payload = (f"*{_good_df17().hex()};\n*{bytes(bad).hex()};\n*5D4D20237A55A6;\n"
               "*0123456789ABCD;\n").encode()
    lines, err = _feed(capsys, "avr", payload)
    # The DF11 of the aircraft just heard clean passes; the flipped DF17 and junk do not.
    assert lines == [f"*{_good_df17().hex().upper()};", "*5D4D20237A55A6;"]
    assert "crc=2" in err


@pytest.mark.parametrize(("argv", "field"), [
    ([*STATE, "--iq", "e.cu8", "--rate-hz", "1e12"], "rate_hz"),  # 2 GB after 110 s before
    (["decode", "--ifile", "x", "--rate-hz", "2e6", "--chunk-samples", "100000000000"],
     "--chunk-samples"),  # a MemoryError traceback before
])
def test_resource_classes_fail_in_bounded_memory(tmp_path, argv, field) -> None:
    r = run_limited(argv, address_space_bytes=768 * 1024 * 1024, cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and field in r.stderr
    assert list(tmp_path.iterdir()) == []
