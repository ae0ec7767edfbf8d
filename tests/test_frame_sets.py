"""benchmarks/frame_sets.py: the digest of one short seeded scene is the same run to run, and
--compare reports a changed frame (the first one that differs) and exits 1, a bad file 2."""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import frame_sets  # noqa: E402

ONE = ["--only", "curve_2.4_16dB"]  # 1000 frames at 16 dB, about 1 s to make and decode


def test_save_then_compare_is_same_and_a_changed_frame_is_found(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, pk = tmp_path / "fs.json", tmp_path / "fs.pkl"
    assert frame_sets.main(["--save", str(js), "--pickle", str(pk), *ONE]) == 0
    saved = json.loads(js.read_text())["inputs"]["curve_2.4_16dB"]
    assert saved["frames"] > 900 and saved["stats"]["accepted"] == saved["frames"]
    capsys.readouterr()
    assert frame_sets.main(["--compare", str(js), *ONE]) == 0  # decoded again: same digest
    assert "curve_2.4_16dB         same" in capsys.readouterr().out

    full = pickle.loads(pk.read_bytes())
    d, t, ts, lvl, bits = full["curve_2.4_16dB"][5]
    full["curve_2.4_16dB"][5] = (d, t + 1e-9, ts, lvl, bits)
    pk.write_bytes(pickle.dumps(full))
    doc = json.loads(js.read_text())
    doc["inputs"]["curve_2.4_16dB"]["sha256"] = frame_sets.digest(full["curve_2.4_16dB"])
    js.write_text(json.dumps(doc))
    assert frame_sets.main(["--compare", str(js), "--pickle", str(pk), *ONE]) == 1
    out = capsys.readouterr().out
    assert "curve_2.4_16dB         DIFFERENT" in out and "frame 5: saved" in out
    assert "1 of 1 inputs DIFFERENT" in out


def test_bad_compare_file_exits_2_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{\"frames\": 3}")
    assert frame_sets.main(["--compare", str(bad), *ONE]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("frame_sets: --compare ") and str(bad) in err and "\n" not in err
