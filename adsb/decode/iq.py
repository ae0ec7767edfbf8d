"""I/Q sample formats (cu8, cs8, cf32) to magnitude, full scale = 1.0."""

from __future__ import annotations

import numpy as np
from numba import njit, types

from adsb.iq_formats import bytes_per_sample


def _pair_lut(signed: bool) -> np.ndarray:
    # Index is the little-endian uint16 of one (I, Q) byte pair: I in the low byte.
    v = np.arange(256, dtype=np.float64)
    if signed:
        v = np.where(v >= 128, v - 256, v) / 128.0
    else:
        v = (v - 127.5) / 127.5
    i = np.tile(v, 256)  # low byte varies fastest
    q = np.repeat(v, 256)
    return np.sqrt(i * i + q * q).astype(np.float32)


_LUT = {"cu8": _pair_lut(False), "cs8": _pair_lut(True)}


# bytes give a read-only array, a bytearray or numpy array a writable one.
_PAIRS = (types.Array(types.uint16, 1, "C", readonly=True), types.uint16[::1])


@njit([types.float32[::1](pairs, types.float32[::1]) for pairs in _PAIRS], cache=True,
      nogil=True)
def _lut_magnitude(pairs: np.ndarray, lut: np.ndarray) -> np.ndarray:
    # lut[pairs] as a compiled loop: ~1 ns a sample, where numpy's fancy indexing takes
    # ~5-6 (its general path per element); and it runs without the GIL (parallel workers).
    out = np.empty(pairs.size, np.float32)
    for i in range(pairs.size):
        out[i] = lut[pairs[i]]
    return out


def magnitude(raw: bytes | bytearray | memoryview | np.ndarray, fmt: str) -> np.ndarray:
    """Convert whole complex samples of `fmt` to float32 magnitude (1.0 = full scale)."""
    bps = bytes_per_sample(fmt)
    buf = np.frombuffer(raw, dtype=np.uint8) if not isinstance(raw, np.ndarray) else raw
    if buf.size % bps:
        raise ValueError(f"{fmt}: {buf.size} bytes is not a whole number of {bps}-byte samples")
    if fmt == "cf32":
        c = buf.view(np.complex64)
        return np.abs(c).astype(np.float32, copy=False)
    pairs = buf.view("<u2")
    if pairs.flags.aligned and pairs.flags.c_contiguous and pairs.dtype.isnative:
        return _lut_magnitude(pairs, _LUT[fmt])
    return _LUT[fmt][pairs]
