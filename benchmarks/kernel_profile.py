"""Where the decoder's compiled time goes: a perf profile of the numba kernels by function.

Decodes modes1.bin (its 2.4 Msps copy, or the 2.0 Msps original) with one Decoder while
`perf record` samples this process, then names each sample's compiled function. numba's
JIT code has no symbols perf can read, so the object code the cache loader hands to the
JIT (one ELF object per entry kernel, with every callee it links) is kept as it loads, its
function symbols are read with `readelf`, and each object's load address is found from its
entry point (`get_pointer_to_function`). Stages inlined into `demodulate` (the 32-phase
test, the slicer, the judge) count as `demodulate`.

Needs `perf` (Debian: linux-perf; without it the profile is skipped) and binutils'
`readelf`, and the kernels in numba's cache (`adsb-bridge warm`: a kernel compiled in this
process has no object to read, and that is an error).

    .venv/bin/python benchmarks/kernel_profile.py [--copies 30] [--rate 2.4e6] [--top 25]
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numba.core.codegen as numba_codegen

# Keep each object the cache loader hands to the JIT (before anything is loaded).
_OBJECTS: dict[int, bytes] = {}
_set_compiled_object = numba_codegen.CPUCodeLibrary._set_compiled_object


def _keep_object(self: Any, value: bytes) -> None:
    _OBJECTS[id(self)] = value
    _set_compiled_object(self, value)


numba_codegen.CPUCodeLibrary._set_compiled_object = _keep_object  # type: ignore[method-assign]  # capture

sys.path.insert(0, str(Path(__file__).resolve().parent))
from decode_modes1 import MODES1, resample_cu8  # noqa: E402

from adsb.decode import demod, iq, pipeline  # noqa: E402


def decode(data: bytes, rate_hz: float) -> int:
    """Frames from data (cu8) through one Decoder, in the CLI's chunk size."""
    dec = pipeline.Decoder(rate_hz, "cu8")
    n = 0
    for i in range(0, len(data), 1 << 19):
        n += len(dec.feed(data[i:i + (1 << 19)]))
    return n + len(dec.flush())


def functions(path: Path) -> dict[str, tuple[int, int]]:
    """Function symbols of an ELF object: name -> (offset, size)."""
    out = subprocess.run(["readelf", "-sW", str(path)], capture_output=True, text=True,
                         check=True).stdout
    syms = {}
    for line in out.splitlines():
        f = line.split()
        if len(f) >= 8 and f[3] == "FUNC" and f[6].isdigit():
            syms[f[7]] = (int(f[1], 16), int(f[2]))
    return syms


def loaded_code(tmp: Path) -> list[tuple[int, int, str]]:
    """(start address, end address, function) of every compiled function loaded."""
    spans = []
    for mod in (demod, iq):
        for name in dir(mod):
            disp = getattr(mod, name)
            for cres in getattr(disp, "overloads", {}).values():
                obj = _OBJECTS.get(id(cres.library))
                if obj is None:
                    continue
                path = tmp / f"{name}.o"
                path.write_bytes(obj)
                syms = functions(path)
                entry = cres.fndesc.llvm_func_name
                if entry not in syms:
                    continue
                base = cres.library.get_pointer_to_function(entry) - syms[entry][0]
                spans += [(base + off, base + off + size, sym)
                          for sym, (off, size) in syms.items()]
    return sorted(spans)


def short(symbol: str) -> str:
    """A mangled numba symbol as its dotted name (_ZN4adsb6decode5demod10demodulateB3v85...
    -> adsb.decode.demod.demodulate); other symbols as they are."""
    rest = symbol.split("_ZN", 1)[1] if "_ZN" in symbol else ""
    parts = []
    while rest and rest[0].isdigit():
        digits = re.match(r"\d+", rest)
        assert digits is not None
        n = int(digits.group())
        parts.append(rest[len(digits.group()):len(digits.group()) + n])
        rest = rest[len(digits.group()) + n:]
    return ".".join(parts) if parts else symbol


def main() -> int:
    """Print each compiled function's share of the samples."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=30, help="copies of modes1.bin decoded")
    ap.add_argument("--rate", type=float, default=2.4e6, choices=[2.0e6, 2.4e6])
    ap.add_argument("--top", type=int, default=25, help="functions listed")
    a = ap.parse_args()
    for tool, package in (("perf", "linux-perf"), ("readelf", "binutils")):
        if shutil.which(tool) is None:  # an optional tool: `make bench` goes on without it
            print(f"kernel_profile: skipped, `{tool}` not found (Debian: {package})",
                  file=sys.stderr)
            return 0
    raw = MODES1.read_bytes()
    if a.rate == 2.4e6:
        raw = resample_cu8(raw, 6, 5)
    decode(raw, a.rate)  # loads every kernel from the cache
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        spans = loaded_code(tmp)
        found = {short(name) for _, _, name in spans}
        missing = [k for k in ("demodulate", "sync_search", "noise_floor")
                   if f"adsb.decode.demod.{k}" not in found]
        if missing:
            print(f"kernel_profile: {', '.join(missing)} did not come from numba's cache "
                  "(compiled here, so their code has no object to read): run "
                  "`adsb-bridge warm`, then this again", file=sys.stderr)
            return 2
        data = tmp / "perf.data"
        perf = subprocess.Popen(["perf", "record", "-q", "-F", "4999", "-p", str(os.getpid()),
                                 "-o", str(data)])
        time.sleep(1.0)  # perf attaches (it says nothing when it has)
        if perf.poll() is not None:
            print(f"kernel_profile: perf record exited ({perf.returncode}) before the "
                  "decode: may it attach to this process? (kernel.perf_event_paranoid, "
                  "or run as root)", file=sys.stderr)
            return 2
        t = time.process_time()
        frames = decode(raw * a.copies, a.rate)
        cpu_s = time.process_time() - t
        perf.send_signal(signal.SIGINT)
        perf.wait()
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip"],
                                capture_output=True, text=True)
        ips = script.stdout.split()
        if script.returncode != 0 or not ips:
            print(f"kernel_profile: perf recorded no samples ({script.stderr.strip()})",
                  file=sys.stderr)
            return 2
    starts = [s for s, _, _ in spans]
    counts: collections.Counter[str] = collections.Counter()
    for ip_text in ips:
        ip = int(ip_text, 16)
        k = bisect.bisect_right(starts, ip) - 1
        inside = k >= 0 and ip < spans[k][1]
        counts[short(spans[k][2]) if inside else "(outside the kernels)"] += 1
    total = sum(counts.values())
    print(f"modes1.bin x{a.copies} at {a.rate / 1e6:.1f} Msps: {frames} frames, "
          f"{len(raw) * a.copies / 2 / cpu_s / 1e6:.1f} Msps per CPU-s under perf; "
          f"{total} samples")
    for name, k in counts.most_common(a.top):
        print(f"  {100 * k / total:5.1f} %  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
