"""Frame sets of the demodulator on fixed inputs: proves a kernel change loses no frame.

Per input it records the frame count, the stats counters and a sha256 over the frame list
(each frame's bytes, start `t_s`, Beast timestamp, level `rssi_dbfs` and bits fixed, the
floats exactly). Inputs: modes1.bin (tests/fixtures) at 2.0 Msps whole and in 100,001-byte
chunks and its 2.4 Msps copy; the sensitivity scenes (2 rates x 12-30 / 8-12 dB x 5
seeds, 3000 frames) and SNR-curve scenes (4-19 dB every 3 dB, 1000 frames) of
adsb.synth; the busy and airport-busy scenes; 20 s of noise at each rate and 60 s at
2.4 Msps. Every scene is seeded, so the same code gives the same digest.

    .venv/bin/python benchmarks/frame_sets.py --save benchmarks/frame_sets.json
        [--pickle FULL.pkl]            # the full frames too, for a frame-by-frame diff
    .venv/bin/python benchmarks/frame_sets.py --compare benchmarks/frame_sets.json
        [--pickle FULL.pkl]            # with the old full frames: the first differing one
    [--quick]                          # a subset: modes1 2.0/2.4, 4 curve scenes, 2 s noise
    [--only SUBSTR]                    # only inputs whose name contains SUBSTR

--compare exits 1 if any input differs (or is missing), 0 if all are the same.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from decode_modes1 import MODES1, resample_cu8  # noqa: E402
from decode_throughput import noise_cu8  # noqa: E402

from adsb.decode.pipeline import DecodeStats, decode_iq  # noqa: E402
from adsb.encode.ppm import to_bytes  # noqa: E402
from adsb.synth import frame_mix, scene  # noqa: E402
from adsb.types import Frame  # noqa: E402

SCENE_CHUNK = 1 << 19  # bytes, as the CLI and benchmarks/sensitivity.py read
STAT_FIELDS = ("samples", "preambles", "accepted", "repaired", "candidates", "synced",
               "dropped_bytes")
FrameKey = tuple[str, float, int, float, int]  # data hex, t_s, timestamp, rssi, bits fixed


@dataclass(frozen=True)
class Input:
    """One named input: a factory of its cu8 chunks and its sample rate."""

    name: str
    rate_hz: float
    chunks: Callable[[], Iterator[bytes]]
    quick: bool = False


def split(raw: bytes, step: int | None) -> Callable[[], Iterator[bytes]]:
    """The chunks of raw, `step` bytes each (None: one chunk)."""
    def gen() -> Iterator[bytes]:
        if step is None:
            yield raw
            return
        for i in range(0, len(raw), step):
            yield raw[i:i + step]
    return gen


def synth_scene(rate_hz: float, n_frames: int, snr_db: tuple[float, float], seed: int,
                **kw: Any) -> Callable[[], Iterator[bytes]]:
    """A seeded adsb.synth scene, built when first read (as sensitivity.py builds it)."""
    def gen() -> Iterator[bytes]:
        rng = np.random.default_rng(seed)
        iq, _ = scene(rng, rate_hz, frame_mix(rng, n_frames), snr_db, **kw)
        yield from split(to_bytes(iq, "cu8"), SCENE_CHUNK)()
    return gen


def noise(rate_hz: float, seconds: float, seed: int) -> Callable[[], Iterator[bytes]]:
    """Seeded Gaussian noise, made 0.1 s at a time (memory stays flat over 60 s)."""
    def gen() -> Iterator[bytes]:
        rng = np.random.default_rng(seed)
        n, step = int(seconds * rate_hz), int(0.1 * rate_hz)
        for i in range(0, n, step):
            yield noise_cu8(rng, min(step, n - i))
    return gen


def inputs() -> list[Input]:
    """Every input, in a fixed order (the quick subset flagged)."""
    raw = MODES1.read_bytes()
    out = [Input("modes1_2.0", 2e6, split(raw, None), True),
           Input("modes1_2.0_c100001", 2e6, split(raw, 100_001)),
           Input("modes1_2.4", 2.4e6, split(resample_cu8(raw, 6, 5), None), True)]
    for rate in (2.4e6, 2.0e6):
        r = f"{rate / 1e6:.1f}"
        for lo, hi in ((12, 30), (8, 12)):
            for seed in range(1, 6):
                out.append(Input(f"sens_{r}_{lo}-{hi}_s{seed}", rate,
                                 synth_scene(rate, 3000, (lo, hi), seed)))
        for db in range(4, 21, 3):
            out.append(Input(f"curve_{r}_{db}dB", rate,
                             synth_scene(rate, 1000, (db, db), 1 + db),
                             quick=db in (10, 16)))
    out.append(Input("busy_2.4", 2.4e6, synth_scene(2.4e6, 3000, (8.0, 30.0), 7)))
    out.append(Input("airport_2.4", 2.4e6, synth_scene(2.4e6, 3000, (8.0, 30.0), 8,
                                                        gap_us=(200.0, 1800.0))))
    out.append(Input("noise_2.4_20s", 2.4e6, noise(2.4e6, 20.0, 9)))
    out.append(Input("noise_2.0_20s", 2e6, noise(2e6, 20.0, 10)))
    out.append(Input("noise_2.4_60s", 2.4e6, noise(2.4e6, 60.0, 11)))
    out.append(Input("noise_2.4_2s", 2.4e6, noise(2.4e6, 2.0, 12), True))
    return out


def frame_key(f: Frame) -> FrameKey:
    """What must not change in a frame, as a hashable tuple."""
    return (f.data.hex(), f.t_s, f.timestamp_12mhz, f.rssi_dbfs, f.corrected_bits)


def digest(keys: list[FrameKey]) -> str:
    """sha256 over the frame list, floats by their exact hex form."""
    h = hashlib.sha256()
    for d, t, ts, lvl, bits in keys:
        h.update(f"{d} {t.hex()} {ts} {lvl.hex()} {bits}\n".encode())
    return h.hexdigest()


def run_input(inp: Input) -> tuple[dict[str, Any], list[FrameKey]]:
    """Decode one input: its summary record and its full frame list."""
    st = DecodeStats()
    keys = [frame_key(f) for f in decode_iq(inp.chunks(), inp.rate_hz, "cu8", stats=st)]
    stats: dict[str, Any] = {k: getattr(st, k) for k in STAT_FIELDS}
    stats["by_df"] = {str(k): v for k, v in sorted(st.by_df.items())}
    return {"rate_hz": inp.rate_hz, "frames": len(keys), "sha256": digest(keys),
            "stats": stats}, keys


def run_all(sel: list[Input]) -> tuple[dict[str, dict[str, Any]], dict[str, list[FrameKey]]]:
    """Decode every selected input, printing progress per input (CPU time of the process,
    all decoding workers and the input's making included)."""
    summary: dict[str, dict[str, Any]] = {}
    full: dict[str, list[FrameKey]] = {}
    t0 = time.monotonic()
    for i, inp in enumerate(sel, 1):
        c0, w0 = time.process_time(), time.monotonic()
        summary[inp.name], full[inp.name] = run_input(inp)
        s = summary[inp.name]
        print(f"[{i:2d}/{len(sel)}] {inp.name:22s} {s['frames']:5d} frames  "
              f"{s['sha256'][:12]}  build+decode cpu {time.process_time() - c0:5.1f} s  wall "
              f"{time.monotonic() - w0:5.1f} s  (total {time.monotonic() - t0:.0f} s)",
              flush=True)
    return summary, full


def first_difference(old: list[FrameKey], new: list[FrameKey]) -> str:
    """The first index at which two frame lists differ, with both frames."""
    for i, (a, b) in enumerate(zip(old, new, strict=False)):
        if a != b:
            return f"frame {i}: saved {a} now {b}"
    i = min(len(old), len(new))
    return f"frame {i}: saved {old[i] if i < len(old) else 'none'} now " \
           f"{new[i] if i < len(new) else 'none'}"


def compare(saved: dict[str, Any], now: dict[str, dict[str, Any]],
            saved_full: dict[str, list[FrameKey]] | None,
            now_full: dict[str, list[FrameKey]]) -> int:
    """Print same/different per input; the number of inputs that differ."""
    bad = 0
    for name, s in now.items():
        old = saved.get(name)
        if old is None:
            print(f"{name:22s} MISSING from the saved file")
            bad += 1
            continue
        same = old["sha256"] == s["sha256"] and old["stats"] == s["stats"] \
            and old["frames"] == s["frames"]
        if same:
            print(f"{name:22s} same       {s['frames']:5d} frames")
            continue
        bad += 1
        print(f"{name:22s} DIFFERENT  {old['frames']:5d} -> {s['frames']:5d} frames")
        for k in old["stats"]:
            if old["stats"][k] != s["stats"].get(k):
                print(f"    stats {k}: {old['stats'][k]} -> {s['stats'].get(k)}")
        if saved_full is not None and name in saved_full:
            print("    " + first_difference(saved_full[name], now_full[name]))
        elif old["sha256"] != s["sha256"]:
            print("    (give --pickle with the saved full frames for the first differing one)")
    print("ALL SAME" if bad == 0 else f"{bad} of {len(now)} inputs DIFFERENT")
    return bad


def main(argv: list[str] | None = None) -> int:
    """Save or compare the frame sets; exit 1 on any difference, 2 on bad arguments."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--save", metavar="FILE", help="write the digests (JSON)")
    mode.add_argument("--compare", metavar="FILE", help="recompute and compare to FILE")
    ap.add_argument("--pickle", metavar="FILE",
                    help="with --save: write the full frames; with --compare: read them")
    ap.add_argument("--quick", action="store_true", help="the quick subset (under a minute)")
    ap.add_argument("--only", default="", metavar="SUBSTR", help="inputs whose name has it")
    a = ap.parse_args(argv)
    saved: dict[str, Any] | None = None
    saved_full: dict[str, list[FrameKey]] | None = None
    if a.compare:
        try:
            saved = json.loads(Path(a.compare).read_text())["inputs"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"frame_sets: --compare {a.compare}: not a saved frame-set file ({e!r})",
                  file=sys.stderr)
            return 2
        if a.pickle:
            try:
                with open(a.pickle, "rb") as f:
                    saved_full = pickle.load(f)
            except (OSError, EOFError, pickle.UnpicklingError) as e:
                print(f"frame_sets: --pickle {a.pickle}: cannot be read ({e!r})",
                      file=sys.stderr)
                return 2
    sel = [i for i in inputs() if (i.quick or not a.quick) and a.only in i.name]
    if not sel:
        print("frame_sets: --only matches no input", file=sys.stderr)
        return 2
    print(f"{len(sel)} inputs", flush=True)
    summary, full = run_all(sel)
    print(f"{sum(s['frames'] for s in summary.values())} frames in all")
    if saved is not None:
        return 1 if compare(saved, summary, saved_full, full) else 0
    Path(a.save).write_text(json.dumps({"inputs": summary}, indent=1) + "\n")
    if a.pickle:
        with open(a.pickle, "wb") as f:
            pickle.dump(full, f)
    print(f"saved {a.save}" + (f" and {a.pickle}" if a.pickle else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
