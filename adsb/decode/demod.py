"""Mode S demodulator: magnitude samples at any rate >= 2 Msps to CRC-checked frames.

How it works (our own design; the ideas are those of dump1090-fa's demod_2400 and readsb):

* The magnitude samples are treated as a piecewise-constant signal, and a running sum
  gives the exact integral of it over any window with fractional ends. A half-bit
  ("chip", 0.5 us) is then a window of 1.0 samples at 2.0 Msps, 1.2 at 2.4 Msps, 4.0 at
  8 Msps: the same code works at every rate, and the frame start can be placed at any
  sub-sample phase. This is the rate-independent form of dump1090-fa's phase correlators.
* Stage 1, per sample: the four preamble pulses must clear a multiple of the adaptive
  noise floor (per 1024-sample block, the Rayleigh mean implied by its 20th percentile,
  averaged over +-4 blocks). Cheap; most samples fail the first comparison.
* Stage 2, per candidate: the preamble is correlated at 32 sub-sample phases over
  [-1, +2) samples (a quarter of them first, with eased thresholds, since most candidates
  are noise); phases whose pulses stand out from the preamble's quiet parts are kept, the
  best few are sliced into 112 bits (first chip > second chip, then with the neighbours'
  spill taken off), and each is scored by CRC: clean, 1-bit repaired (2-bit if asked), or
  an address/parity frame whose address the recent-ICAO table knows. The best-scoring
  phase wins.
* A decoded frame's span is skipped, less its last 8 us, where a following frame's
  preamble may start; those 8 us are skipped too when nothing follows the frame's end.
* Overlap: when a frame B is decoded, a frame A that ends under B's preamble is looked
  for with B's pulses known (_recover_under): A's chips under B's pulses are ignored and
  such bits are read from their clean chip, so A survives a stronger B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, get_type_hints

import numpy as np
from numba import njit, typeof, types

from adsb.decode.borrow import borrowed, keep

PREAMBLE_US = 8.0
PULSES_US = (0.0, 1.0, 3.5, 4.5)
PULSE_WIDTH_US = 0.5  # a preamble pulse is one chip
# The preamble's window edges (us from its start): pulse a starts at edge 2a and ends at
# 2a + 1, the preamble ends at the last; its quiet parts are what lies in no pulse.
PREAMBLE_EDGES_US = tuple(e for t in PULSES_US for e in (t, t + PULSE_WIDTH_US)) + (PREAMBLE_US,)
N_EDGES = len(PREAMBLE_EDGES_US)
CHIP_EDGES = 1 + 2 * 112  # the slicer's edges of a long frame: its start, then per bit two
RANK_BITS = 8  # data bits a phase on a decoded frame's tail is ranked by (_score_phases)
TABLE_EDGES = CHIP_EDGES + 3 * RANK_BITS  # a phase's row of the chip table: the slicer's
# edges, then the ranking's (per bit its start, middle and end, as _data_chips adds them)
CHIP_TABLE_FROM = 1024  # the chip table serves hits from this sample on (below: a frame
# spans much of a binade, and the few hits there slice as before)
QUIET_US = PREAMBLE_US - PULSE_WIDTH_US * len(PULSES_US)  # the quiet parts' length (6 us)
NOISE_BLOCK = 1024  # samples per noise-floor block
NOISE_SPAN = 4  # blocks each side averaged
NOISE_STRIDE = 4  # every 4th sample of a block enters its percentile
# Rayleigh: mean = sigma*sqrt(pi/2), 20th percentile = sigma*sqrt(-2 ln 0.8).
NOISE_Q20_TO_MEAN = math.sqrt(math.pi / 2) / math.sqrt(-2 * math.log(0.8))
# Lowest noise mean the floor may report (full scale 1.0; half a u8 code). Digital silence
# (a dongle dropout, a zero-padded file) would otherwise give a floor of 0, every sample
# would pass stage 1 and stage 2 would run 32 phases on each: ~100x slower than noise.
MIN_NOISE_MEAN = 1.0 / 256.0

MAX_PHASES = 32


class KernelParams(NamedTuple):
    """DemodParams as the compiled kernel takes them (a numba named tuple of fixed types)."""

    stage1_k: float
    stage1_sum: float
    stage1_gap: float
    stage1_weakest: float
    isi: float
    repair_rank: int
    repair_snr: float
    rank_data: bool
    step2: bool
    n_looks: int
    soft_bits: int
    pulse_to_gap: float
    pulse_to_noise: float
    n_phases: int
    n_decode: int
    coarse: float


@dataclass(frozen=True)
class DemodParams:
    """Detection thresholds (ratios of levels); defaults tuned on modes1.bin and the
    synthetic sensitivity mix (benchmarks/sensitivity.py)."""

    stage1_k: float = 1.0  # first preamble pulse sample over this many noise means
    stage1_sum: float = 4.6  # the four pulse samples sum over this many times that
    stage1_gap: float = 0.45  # mean quiet-part sample over mean pulse sample, at most
    stage1_weakest: float = 0.6  # weakest pulse sample over mean quiet-part sample, at least
    isi: float = 0.15  # spill of a pulse into a neighbouring chip, as a share of its level
    repair_rank: int = 8  # in a faint frame, a repaired bit must be among this many
    repair_snr: float = 3.0  # least certain bits; faint: pulses under this many noise means
    rank_data: bool = True  # on a frame's tail, rank phases by the first data bits
    step2: bool = False  # after any failed candidate, go on two samples later (faster)
    n_looks: int = 1  # spill-corrected looks after a failed slice (0: none)
    soft_bits: int = 0  # soft repair (off): flip up to this many of the 6 least certain bits
    pulse_to_gap: float = 1.3  # weakest preamble pulse over the mean of its quiet parts
    pulse_to_noise: float = 1.6  # mean preamble pulse level over the noise mean
    n_phases: int = 32  # preamble phases tried over [-1, +2) samples of a stage-1 hit
    n_decode: int = 8  # best phases sliced into bits and scored
    coarse: float = 0.85  # a coarse phase test first, thresholds times this (0: off)

    def kernel(self) -> KernelParams:
        """The parameters as the compiled kernel takes them (each field cast to its type,
        so the kernel is compiled for one set of types only)."""
        if not 1 <= self.n_phases <= MAX_PHASES:
            raise ValueError(f"n_phases: {self.n_phases} is not in 1..{MAX_PHASES}")
        kinds = get_type_hints(KernelParams)  # float, int or bool
        return KernelParams(*(kinds[f](getattr(self, f)) for f in KernelParams._fields))


class CrcTables(NamedTuple):
    """The CRC and repair tables the kernel reads (adsb.crc, adsb.decode.repair)."""

    syn1_112: np.ndarray  # 1-bit syndromes of long frames (sorted) and their positions
    pos1_112: np.ndarray
    syn1_56: np.ndarray  # 1-bit syndromes of DF11 without its interrogator bits
    pos1_56: np.ndarray
    syn2: np.ndarray  # 2-bit syndromes of long frames (used when use2)
    pos2: np.ndarray
    use2: bool
    crc: np.ndarray  # the CRC-24 byte table
    ebit112: np.ndarray  # the syndrome of each single-bit error
    ebit56: np.ndarray


class IcaoTable(NamedTuple):
    """The recent-ICAO filter (repair.IcaoFilter's arrays, updated in place)."""

    keys: np.ndarray
    times: np.ndarray
    ttl: float


# Scores of a decoded candidate (higher is better).
S_NONE, S_SOFT, S_AP, S_FIX2, S_FIX1, S_IID, S_CLEAN11, S_CLEAN = 0, 1, 2, 3, 4, 5, 6, 7
SOFT_CANDIDATES = 6  # least certain bits a soft repair may choose from


@njit(cache=True, error_model="numpy", inline="always")
def _integ(c, m, a, b):
    # Exact integral of the piecewise-constant signal m over [a, b) via running sum c
    # (a >= 0: the index is read unsigned, as in _cum).
    ia = int(a)
    ib = int(b)
    ua = np.uint64(ia)
    ub = np.uint64(ib)
    return (c[ub] + (b - ib) * m[ub]) - (c[ua] + (a - ia) * m[ua])


@njit(cache=True, error_model="numpy", inline="always")
def _cum(c, m, x):
    # Running integral of m up to x; chip edges are shared, so each is evaluated once.
    # x >= 0 at every call (a phase starting before the buffer is skipped first), so the
    # index is read unsigned: numba then drops its wrap-around of a negative index (a
    # shift, two ands and an add for each of the two reads).
    i = int(x)
    u = np.uint64(i)
    return c[u] + (x - i) * m[u]


@njit(cache=True, error_model="numpy", inline="always")
def _preamble_levels(pa, pb, pc, pd, span, sp):
    # (weakest pulse, mean pulse, mean quiet part, second-weakest pulse) per sample, from
    # the four pulse integrals and the preamble's whole integral (span).
    half = 0.5 * sp
    g = (span - (pa + pb + pc + pd)) / (6.0 * sp)
    lo1 = min(pa, pb)
    hi1 = max(pa, pb)
    lo2 = min(pc, pd)
    hi2 = max(pc, pd)
    second = min(max(lo1, lo2), min(hi1, hi2))
    return min(lo1, lo2) / half, (pa + pb + pc + pd) / (4.0 * half), g, second / half


@njit(cache=True, error_model="numpy", inline="always")
def _preamble(c, m, t0, sp):
    # _preamble_levels of a preamble at t0.
    half = 0.5 * sp
    # The ten windows share their edges: nine running-sum reads instead of twenty.
    e0 = _cum(c, m, t0)
    pa = _cum(c, m, t0 + half) - e0
    e2 = _cum(c, m, t0 + sp)
    pb = _cum(c, m, t0 + sp + half) - e2
    e4 = _cum(c, m, t0 + 3.5 * sp)
    pc = _cum(c, m, t0 + 4.0 * sp) - e4
    e6 = _cum(c, m, t0 + 4.5 * sp)
    pd = _cum(c, m, t0 + 5.0 * sp) - e6
    return _preamble_levels(pa, pb, pc, pd, _cum(c, m, t0 + 8.0 * sp) - e0, sp)


# Every kernel is compiled with error_model="numpy": a float division is the division alone,
# not a test of its divisor for zero and a branch to raise ZeroDivisionError (no divisor
# here can be zero; the quotients are the same).
#
# Explicit signatures of the entry kernels (issue 18): each is only ever called with one
# set of types (pipeline.Decoder), so each is compiled once, at import, for those; an int
# where a float is declared is converted instead of compiling a second specialisation.
_F32 = types.float32[::1]
_F64 = types.float64[::1]
_I64 = types.int64[::1]
_U32 = types.uint32[::1]
_I16_2 = types.int16[:, ::1]
_U8_2 = types.uint8[:, ::1]
_INT = types.int64
_FLT = types.float64


@njit(_F64(_F32, _F64), cache=True, nogil=True, error_model="numpy")
def _running_sum(m: np.ndarray, out: np.ndarray) -> np.ndarray:
    # out[i] = sum of m[:i] in float64, so window integrals stay exact over long buffers;
    # returns out[:m.size + 1].
    acc = 0.0
    out[0] = 0.0
    for i in range(m.size):
        acc += m[i]
        out[i + 1] = acc
    return out[:m.size + 1]


class RunningSum:
    """The running sum a chunk's scan integrates over, in one buffer reused from chunk to
    chunk (a fresh 8-bytes-a-sample array per chunk costs a page fault every 512 samples)."""

    def __init__(self) -> None:
        self._buf = np.zeros(1, np.float64)

    def of(self, m: np.ndarray) -> np.ndarray:
        """The running sum of m (float64[m.size + 1]), valid until the next call."""
        if self._buf.size < m.size + 1:
            self._buf = np.empty(m.size + 1 + m.size // 4, np.float64)
        return _running_sum(m, self._buf)


NOISE_BRACKET = (0.88, 1.14)  # around the last block's 20th percentile: where to look first


@njit(cache=True, error_model="numpy")
def _kth_near(x: np.ndarray, k: int, guess: np.float32, buf: np.ndarray) -> np.float32:
    """The k-th smallest (from 0) of x if it lies in NOISE_BRACKET times guess, else -1.

    With n_lo values below the bracket and n_hi up to its top, the k-th lies in it exactly
    when n_lo <= k < n_hi, and is then the (k - n_lo)-th of the values in it: two counting
    passes (no branch), and a sort of the ~7 % of the values that are in the bracket, in
    place of a selection over all (np.partition, a copy and ~6 us a block). The neighbour
    blocks' noise is alike, so nearly every block is found so; the value is the same. NaN
    is in neither count nor the bracket, and is last in np.partition's order too.
    """
    lo = guess * np.float32(NOISE_BRACKET[0])
    hi = guess * np.float32(NOISE_BRACKET[1])
    n_lo = 0
    n_hi = 0
    for i in range(x.size):
        v = x[i]
        n_lo += v < lo
        n_hi += v <= hi
    if not (guess > 0.0 and n_lo <= k < n_hi):
        return np.float32(-1.0)
    cnt = 0
    for i in range(x.size):
        v = x[i]
        buf[cnt] = v
        cnt += (v >= lo) & (v <= hi)
    for i in range(1, cnt):  # insertion sort: a few dozen values
        v = buf[i]
        j = i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    return buf[k - n_lo]


@njit(_F32(_F32, _INT, _INT), cache=True, nogil=True, error_model="numpy")
def noise_floor(m, block, span):
    """Per-block noise mean, robust to traffic: from the block's 20th percentile.

    In busy air a block mean is raised by pulses and their band-limited edges; the lowest
    fifth of the samples is still noise while under ~60 % of a block holds signal. For
    Rayleigh noise the mean is NOISE_Q20_TO_MEAN times the 20th percentile. Blocks are
    then averaged over +-span neighbours.
    """
    nb = m.size // block
    if nb == 0:
        out = np.empty(1, np.float32)
        out[0] = max(m.mean() if m.size else np.float32(0.0), np.float32(MIN_NOISE_MEAN))
        return out
    est = np.empty(nb, np.float32)
    k20 = (block // NOISE_STRIDE) // 5
    buf = np.empty(block // NOISE_STRIDE + 1, np.float32)
    q20 = np.float32(-1.0)  # the last block's 20th percentile
    for b in range(nb):
        part = m[b * block:(b + 1) * block:NOISE_STRIDE]
        q20 = _kth_near(part, k20, q20, buf)
        if q20 < 0.0:  # not in the bracket (the first block, a change of level): select
            q20 = np.partition(part, k20)[k20]
        est[b] = max(q20 * NOISE_Q20_TO_MEAN, np.float32(MIN_NOISE_MEAN))
    out = np.empty(nb + 1, np.float32)
    for b in range(nb):
        lo = max(0, b - span)
        hi = min(nb, b + span + 1)
        out[b] = est[lo:hi].mean()
    out[nb] = out[nb - 1]  # the partial tail block
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _icao_of(msg: np.ndarray) -> int:
    # The 24-bit address field AA (bits 8-31) of DF11/17/18.
    return (int(msg[1]) << 16) | (int(msg[2]) << 8) | int(msg[3])


@njit(cache=True, error_model="numpy")
def _icao_slot(keys: np.ndarray, icao: int) -> int:
    mask = keys.size - 1
    h = (icao * 2654435761) & mask
    while keys[h] != -1 and keys[h] != icao:
        h = (h + 1) & mask
    return h


@njit(cache=True, error_model="numpy")
def _icao_known(ic: IcaoTable, icao: int, t: float) -> bool:
    h = _icao_slot(ic.keys, icao)
    return ic.keys[h] == icao and t - ic.times[h] <= ic.ttl


@njit(cache=True, error_model="numpy")
def _learn_icao(ic: IcaoTable, msg: np.ndarray, t_s: float) -> None:
    # A clean DF11/17/18 teaches the ICAO filter (DF18 only for CF 0: an ICAO address).
    if (msg[0] >> 3) == 18 and (msg[0] & 7) != 0:
        return
    aa = _icao_of(msg)
    h = _icao_slot(ic.keys, aa)
    ic.keys[h] = aa
    ic.times[h] = t_s


@njit(cache=True, error_model="numpy")
def _power_db(m, d0, d1):
    # Signal level as the C receivers report it: mean power over the data samples, dBFS.
    pw = 0.0
    for k in range(d0, d1):
        pw += float(m[k]) * float(m[k])
    return 10.0 * math.log10(max(pw / max(d1 - d0, 1), 1e-12))


@njit(cache=True, error_model="numpy")
def _lookup(syns, syn):
    k = np.searchsorted(syns, np.uint32(syn))
    if k < syns.size and syns[k] == syn:
        return k
    return -1


@njit(cache=True, error_model="numpy")
def _crc_syndrome(msg, nbytes, table):
    crc = np.uint32(0)
    for i in range(nbytes - 3):
        crc = ((crc << np.uint32(8)) & np.uint32(0xFFFFFF)) ^ table[((crc >> 16) ^ msg[i]) & 0xFF]
    tail = (np.uint32(msg[nbytes - 3]) << 16) | (np.uint32(msg[nbytes - 2]) << 8)
    tail |= np.uint32(msg[nbytes - 1])
    return int(crc ^ tail)


@njit(cache=True, error_model="numpy", inline="always")
def _score(msg: np.ndarray, tabs: CrcTables, ic: IcaoTable, t_s: float,
           fixpos: np.ndarray) -> tuple[int, int]:
    """Score msg in place (repairing it); returns (score, corrected_bits).

    The flipped bit positions go to fixpos[0:2] (-1 when none)."""
    fixpos[0] = -1
    fixpos[1] = -1
    df = msg[0] >> 3
    nbytes = 14 if df >= 16 else 7
    syn = _crc_syndrome(msg, nbytes, tabs.crc)
    if df == 17 or df == 18 or df == 11:
        if syn == 0:
            return (S_CLEAN if df != 11 else S_CLEAN11), 0
        if df == 11 and (syn & 0xFFFF80) == 0:
            if _icao_known(ic, _icao_of(msg), t_s):
                return S_IID, 0
            return S_NONE, 0
        nfix = 0
        p0 = -1
        p1 = -1
        if df == 11:
            k = _lookup(tabs.syn1_56, syn & 0xFFFF80)  # the table ignores the interrogator bits
            if k >= 0:
                p0 = tabs.pos1_56[k, 0]
                nfix = 1
        else:
            k = _lookup(tabs.syn1_112, syn)
            if k >= 0:
                p0 = tabs.pos1_112[k, 0]
                nfix = 1
            elif tabs.use2:
                k = _lookup(tabs.syn2, syn)
                if k >= 0:
                    p0 = tabs.pos2[k, 0]
                    p1 = tabs.pos2[k, 1]
                    nfix = 2 if p1 >= 0 else 1
        if nfix == 0:
            return S_NONE, 0
        fixpos[0] = p0
        fixpos[1] = p1
        msg[p0 >> 3] ^= np.uint8(0x80 >> (p0 & 7))
        if p1 >= 0:
            msg[p1 >> 3] ^= np.uint8(0x80 >> (p1 & 7))
        in_aa = (8 <= p0 <= 31) or (8 <= p1 <= 31)
        if in_aa or df == 11:  # a repaired DF11 must also come from a known aircraft
            if not _icao_known(ic, _icao_of(msg), t_s):
                return S_NONE, 0
        return (S_FIX1 if nfix == 1 else S_FIX2), nfix
    if df == 0 or df == 4 or df == 5 or df == 16 or df == 20 or df == 21:
        if _icao_known(ic, syn, t_s):
            return S_AP, 0
    return S_NONE, 0


@njit(cache=True, error_model="numpy")
def _weak_bits(conf, nbits, fixpos, max_rank):
    # A real bit error is a bit sliced with little margin; noise that happens to land on a
    # repairable syndrome flips an arbitrary bit, and a bit received with full margin is
    # another message, not an error. So each flipped bit must rank among the max_rank
    # least certain of the frame and have under half the median margin.
    nfix = 1 if fixpos[1] < 0 else 2
    med = np.median(conf[:nbits])
    for f in range(nfix):
        c = conf[fixpos[f]]
        if c >= 0.5 * med:
            return False
        weaker = 0
        for j in range(nbits):
            if conf[j] < c:
                weaker += 1
        if weaker >= max_rank * nfix:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _iid_or_error(msg, nbits, conf, crc_table, fixpos, max_rank):
    """A DF11 whose parity leaves a non-zero interrogator code: a real code, or weak bits
    read wrong? If one or two flips among the code bits clear it and those bits are among
    the least certain of the frame, they are errors: repair them. Returns (score, bits)."""
    syn = _crc_syndrome(msg, 7, crc_table)
    n = 0
    fixpos[0] = -1
    fixpos[1] = -1
    for k in range(7):
        if (syn >> k) & 1:
            if n == 2:
                return S_IID, 0
            fixpos[n] = nbits - 1 - k
            n += 1
    if n == 0 or not _weak_bits(conf, nbits, fixpos, max_rank):
        return S_IID, 0
    for f in range(n):
        j = fixpos[f]
        msg[j >> 3] ^= np.uint8(0x80 >> (j & 7))
    return (S_FIX1 if n == 1 else S_FIX2), n


@njit(cache=True, error_model="numpy")
def _df_without_spill(chip_lo, chip_hi, spill):
    # The DF (bits 0-4) re-sliced with the spill of the neighbours (first slice) off.
    df = 0
    for j in range(5):
        lo = chip_lo[j]
        hi = chip_hi[j]
        if j > 0 and chip_lo[j - 1] <= chip_hi[j - 1]:
            lo -= spill
        if chip_lo[j + 1] > chip_hi[j + 1]:
            hi -= spill
        df = (df << 1) | (1 if lo > hi else 0)
    return df


@njit(cache=True, error_model="numpy")
def _soft_repair(msg: np.ndarray, chip_lo: np.ndarray, chip_hi: np.ndarray, nbits: int,
                 max_flips: int, out: np.ndarray, tabs: CrcTables, ic: IcaoTable,
                 t_s: float) -> tuple[int, int]:
    """Soft-decision (Chase) repair of a DF11/17/18 that failed CRC.

    Tries every set of up to max_flips of the SOFT_CANDIDATES least certain bits outside
    the DF. Kept only if exactly one set gives a clean CRC (DF11: IID 0 too) and the
    repaired address was heard clean recently: the CRC and the known address together
    leave noise no way through. Returns (score, bits flipped); out holds the frame.
    """
    df = msg[0] >> 3
    if not (df == 11 or df == 17 or df == 18):
        return S_NONE, 0
    cand = np.full(SOFT_CANDIDATES, -1, np.int64)
    cval = np.full(SOFT_CANDIDATES, 1e300)
    for j in range(5, nbits):
        v = abs(chip_lo[j] - chip_hi[j])
        if v < cval[SOFT_CANDIDATES - 1]:
            k = SOFT_CANDIDATES - 1
            while k > 0 and cval[k - 1] > v:
                cval[k] = cval[k - 1]
                cand[k] = cand[k - 1]
                k -= 1
            cval[k] = v
            cand[k] = j
    nby = 14 if nbits == 112 else 7
    syn0 = _crc_syndrome(msg, nby, tabs.crc)
    hits = 0
    hit = 0
    nflip = 0
    for mask in range(1, 1 << SOFT_CANDIDATES):
        k = 0
        x = syn0
        for i in range(SOFT_CANDIDATES):
            if (mask >> i) & 1:
                k += 1
                x ^= tabs.ebit112[cand[i]] if nbits == 112 else tabs.ebit56[cand[i]]
        if k <= max_flips and x == 0:
            hits += 1
            hit = mask
            nflip = k
    if hits != 1:
        return S_NONE, 0
    out[:] = msg
    for i in range(SOFT_CANDIDATES):
        if (hit >> i) & 1:
            j = cand[i]
            out[j >> 3] ^= np.uint8(0x80 >> (j & 7))
    if not _icao_known(ic, _icao_of(out), t_s):
        return S_NONE, 0
    return S_SOFT, nflip


@njit(cache=True, error_model="numpy")
def _rank(score, order, n):
    # order[:n] = phase indices by descending score (n <= 32: insertion sort).
    for i in range(n):
        order[i] = i
    for i in range(1, n):
        v = order[i]
        j = i - 1
        while j >= 0 and score[order[j]] < score[v]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = v


@njit(cache=True, error_model="numpy")
def _valid_df(df):
    return df in (0, 4, 5, 11, 16, 17, 18, 20, 21)


@njit(cache=True, error_model="numpy", inline="always")
def _mlse_steps(m, a, w0, w1, w2, j0, j1, c0, c1, back):
    # Viterbi over bits j0..j1-1 from the costs (c0, c1) of the fit up to bit j0 - 1
    # ending in a 0 or a 1; returns the new costs. The state is the previous bit. Samples
    # a+2j and a+2j+1 hold only bits j-1 and j: a 1 starts its pulse in sample a+2j, a 0
    # in a+2j+1, and a pulse spreads over three samples as (w0, w1, w2). Each survivor is
    # a select (the data makes a branch a coin toss); the previous 0 wins a tie.
    for j in range(j0, j1):
        x0 = m[a + 2 * j]
        x1 = m[a + 2 * j + 1]
        e00 = c0 + (x0 - w1) ** 2 + (x1 - (w0 + w2)) ** 2
        e01 = c0 + (x0 - (w0 + w1)) ** 2 + (x1 - (w1 + w2)) ** 2
        e10 = c1 + (x0 - w2) ** 2 + (x1 - (w0 + 0.0)) ** 2
        e11 = c1 + (x0 - (w0 + w2)) ** 2 + (x1 - (w1 + 0.0)) ** 2
        b0 = e10 < e00
        b1 = e11 < e01
        back[j, 0] = b0
        back[j, 1] = b1
        c0 = e10 if b0 else e00
        c1 = e11 if b1 else e01
    return c0, c1


@njit(cache=True, error_model="numpy", inline="always")
def _mlse_trace(back, nb, last, bits):
    # The bits of the best fit of nb bits ending in `last`, traced back; returns the DF.
    bits[nb - 1] = last
    for j in range(nb - 1, 0, -1):
        bits[j - 1] = back[j, bits[j]]
    return (bits[0] << 4) | (bits[1] << 3) | (bits[2] << 2) | (bits[3] << 1) | bits[4]


@njit(cache=True, error_model="numpy")
def _slice_mlse(m, i0, work, back, bits):
    """Slice a 2 Msps frame whose first pulse starts in sample i0 by sequence estimation.

    At 2 samples a bit a pulse filtered by the receiver spreads over three samples, and a
    frame whose edges fall near the sample instants (every pulse two half-level samples)
    leaves first-chip-against-second-chip slicing a coin toss. Here the pulse's three
    sample weights are read off the preamble (pulses 1 and 3 give the first, all four the
    second, pulses 2 and 4 the third) and the bits are the best-fitting sequence (Viterbi,
    two states); bits holds them (margins: _mlse_margins). Returns nbits, 0 if the DF is
    not one of Mode S.
    """
    w0 = 0.5 * (m[i0] + m[i0 + 7])
    w1 = 0.25 * (m[i0 + 1] + m[i0 + 3] + m[i0 + 8] + m[i0 + 10])
    w2 = 0.5 * (m[i0 + 4] + m[i0 + 11])
    a = i0 + 16
    # The costs before bit 1: the preamble's quiet end comes before bit 0.
    c0 = (m[a] - 0.0) ** 2 + (m[a + 1] - w0) ** 2
    c1 = (m[a] - w0) ** 2 + (m[a + 1] - w1) ** 2
    # Most candidates in noise fail the DF: fit 8 bits first (cheap) and check it. The
    # fit of 56 or 112 bits goes on from there (its first steps are the same), and the
    # fit of 56 is the first 56 steps of the fit of 112, its costs kept aside.
    c0, c1 = _mlse_steps(m, a, w0, w1, w2, 1, 8, c0, c1, back)
    if not _valid_df(_mlse_trace(back, 8, 0 if c0 <= c1 else 1, bits)):
        return 0
    c0, c1 = _mlse_steps(m, a, w0, w1, w2, 8, 56, c0, c1, back)
    k0 = c0
    k1 = c1
    c0, c1 = _mlse_steps(m, a, w0, w1, w2, 56, 112, c0, c1, back)
    nbits = 112
    df = _mlse_trace(back, 112, 0 if c0 <= c1 else 1, bits)
    if not _valid_df(df):
        return 0
    if df < 16:
        nbits = 56  # short frame: its fit of 56 bits
        if not _valid_df(_mlse_trace(back, 56, 0 if k0 <= k1 else 1, bits)):
            return 0
    for j in range(nbits):
        if j % 8 == 0:
            work[j >> 3] = 0
        work[j >> 3] |= np.uint8(bits[j] << (7 - (j & 7)))
    return nbits


@njit(cache=True, error_model="numpy")
def _mlse_margins(m, i0, bits, nbits, conf):
    """conf[j]: how much worse the _slice_mlse fit of bits gets with bit j flipped."""
    w0 = 0.5 * (m[i0] + m[i0 + 7])
    w1 = 0.25 * (m[i0 + 1] + m[i0 + 3] + m[i0 + 8] + m[i0 + 10])
    w2 = 0.5 * (m[i0 + 4] + m[i0 + 11])
    a = i0 + 16
    # The fit of bit j's samples and the next bit's, flipped against kept.
    for j in range(nbits):
        e = 0.0
        for flip in range(2):
            bj = bits[j] ^ flip
            err = 0.0
            for k in range(j, min(j + 2, nbits)):
                b = bj if k == j else bits[k]
                pb = (bj if k == j + 1 else (bits[k - 1] if k > 0 else 2))
                sp0 = w1 if pb == 0 else (w2 if pb == 1 else 0.0)
                sp1 = w2 if pb == 0 else 0.0
                p0 = (w0 if b == 1 else 0.0) + sp0
                p1 = (w1 if b == 1 else w0) + sp1
                err += (m[a + 2 * k] - p0) ** 2 + (m[a + 2 * k + 1] - p1) ** 2
            e = err - e if flip == 1 else err
        conf[j] = max(e, 0.0)


@njit(cache=True, error_model="numpy")
def _slice_aligned(m, i0, work, conf):
    """Slice a 2 Msps frame whose chips fall exactly on samples i0 + 16 + k; returns nbits.

    A pulse that starts on a sample instant is sampled at its two half-height edges, so it
    shows as two samples of half its level: a 1 fills its own two chips and a 0 its second
    chip and the next bit's first. The second chip of every bit is then always lit and the
    usual test (first chip > second chip) is a coin toss. Instead the first chip is read as
    a level, less the half pulse a preceding 0 put there (decision feedback). The pulse
    half-level comes from the preamble's samples 0, 2, 7 and 9.
    """
    h = (m[i0] + m[i0 + 2] + m[i0 + 7] + m[i0 + 9]) * 0.25
    prev = 1
    nbits = 112
    for j in range(112):
        if j == 5:
            df = work[0] >> 3
            if not _valid_df(df):
                return 0
            if df < 16:
                nbits = 56
        if j == nbits:
            break
        v = m[i0 + 16 + 2 * j] - (0.0 if prev == 1 else h) - 0.5 * h
        b = 1 if v > 0.0 else 0
        conf[j] = abs(v)
        if j % 8 == 0:
            work[j >> 3] = 0
        work[j >> 3] |= np.uint8(b << (7 - (j & 7)))
        prev = b
    return nbits


@njit(cache=True, error_model="numpy")
def _data_chips(c, m, a, sp, nb):
    # Over nb data bits from a, per sample: (mean lit-chip level, mean chip contrast).
    half = 0.5 * sp
    lit = 0.0
    con = 0.0
    for j in range(nb):
        x = a + j * sp
        lo = _integ(c, m, x, x + half)
        hi = _integ(c, m, x + half, x + sp)
        lit += max(lo, hi)
        con += abs(lo - hi)
    return lit / (nb * half), con / (nb * half)


@njit(cache=True, error_model="numpy")
def _tail_slice(c, m, t0a, nbits, lev_a, nl, t0b, lev_b, sp, isi, msg, conf, kind):
    """Slice frame A (start t0a) whose tail lies under frame B's preamble (start t0b).

    A chip of A that one of B's four pulses covers enough to outweigh half of A's pulse
    is dirty. A bit with one dirty chip is read from its clean chip alone, as a level
    against the midpoint of A's pulse level and the noise; a bit with both chips dirty is
    an erasure. A second look takes the neighbours' spill (isi) off, as the scan does.
    kind[j]: 0 clean, 1 read from one chip, 2 erased; conf[j] the margin.
    """
    half = 0.5 * sp
    mg = 0.2 * sp  # B's band-limited edges reach ~0.2 us past its nominal pulse
    thr = 0.5 * (lev_a + nl) * half
    lim = 0.3 * lev_a * half
    spill = isi * lev_a * half
    a = t0a + PREAMBLE_US * sp
    los = np.empty(nbits)
    his = np.empty(nbits)
    bits = np.empty(nbits, np.int64)
    bits2 = np.empty(nbits, np.int64)
    for j in range(nbits):
        x = a + j * sp
        los[j] = _integ(c, m, x, x + half)
        his[j] = _integ(c, m, x + half, x + sp)
        d_lo = 0.0
        d_hi = 0.0
        for p in range(4):
            p0 = t0b + PULSES_US[p] * sp - mg
            p1 = t0b + PULSES_US[p] * sp + half + mg
            d_lo += max(0.0, min(p1, x + half) - max(p0, x))
            d_hi += max(0.0, min(p1, x + sp) - max(p0, x + half))
        dl = d_lo * lev_b > lim
        dh = d_hi * lev_b > lim
        # 3 (second chip dirty) becomes 1 once read: the caller needs only one-chip/not.
        if dl and dh:
            kind[j] = 2
        elif dl:
            kind[j] = 1
        elif dh:
            kind[j] = 3
        else:
            kind[j] = 0
    for look in range(2):
        for j in range(nbits):
            lo = los[j]
            hi = his[j]
            if look == 1:  # the first look's decisions stand for the neighbours
                if j > 0 and bits[j - 1] == 0:
                    lo -= spill
                if j + 1 < nbits and bits[j + 1] == 1:
                    hi -= spill
            k = kind[j]
            if k == 2:
                b = 1 if lo > hi else 0
                cf = 0.0
            elif k == 1:  # the first chip is dirty: read the second
                b = 0 if hi > thr else 1
                cf = abs(hi - thr)
            elif k == 3:  # the second chip is dirty: read the first
                b = 1 if lo > thr else 0
                cf = abs(lo - thr)
            else:
                b = 1 if lo > hi else 0
                cf = abs(lo - hi)
            if look == 0:
                bits[j] = b
            else:
                bits2[j] = b
                conf[j] = cf
    for k in range(14):
        msg[k] = 0
    for j in range(nbits):
        if kind[j] == 3:
            kind[j] = 1
        if bits2[j]:
            msg[j >> 3] |= np.uint8(0x80 >> (j & 7))


TAIL_FLIP_BITS = 8  # bits a tail recovery may flip among: all erasures, then least certain
TAIL_STARTS = 8  # best-ranked starts a tail recovery slices


@njit(cache=True, error_model="numpy")
def _tail_scan_from(m, t0, nbits, sp, nl):
    """Where the scan must resume after the frame of nbits starting at t0.

    A preamble may start in its last 8 us; that frame's data then begins within 8 us of
    this one's end, where this one no longer is: if those samples are quiet (mean under
    0.85 noise means as estimated; ~0.7 in noise alone, ~1.4 over an 8 dB frame), no
    frame starts on the tail and the scan goes on from the end.
    """
    end = t0 + (PREAMBLE_US + nbits) * sp
    k0 = int(end + 0.5 * sp)  # past the last pulse's decay
    k1 = min(int(end + 9.0 * sp), m.size)
    tot = 0.0
    for k in range(k0, k1):
        tot += m[k]
    if k1 > k0 and tot < 0.85 * nl * (k1 - k0):
        return end - 1.0
    return end - PREAMBLE_US * sp


@njit(cache=True, error_model="numpy")
def _lit_before(m, t0, sp, nl):
    # A frame ending under the preamble at t0 fills half its chips just before it. Over
    # the last 4 us the mean is ~0.7 noise means (as estimated) in noise alone and ~1.7
    # over a 12 dB frame's data.
    k0 = max(int(t0 - 4.0 * sp), 0)
    k1 = int(t0)
    tot = 0.0
    for k in range(k0, k1):
        tot += m[k]
    return tot > 1.2 * nl * max(k1 - k0, 1)


@njit(cache=True, error_model="numpy")
def _tail_starts(c: np.ndarray, m: np.ndarray, t0b: float, sp: float, nl: float,
                 p: KernelParams, busy: np.ndarray, best_t: np.ndarray, best_n: np.ndarray,
                 best_r: np.ndarray) -> None:
    """The TAIL_STARTS best starts of a frame A ending under the preamble at t0b.

    A's start is searched (quarter-sample steps) where its end falls in B's preamble, for
    both lengths; best_t/best_n/best_r get the starts by correlation (-1: none), their
    lengths and whether the preamble was judged on an earlier frame's tail (busy: the start
    and end of the last frame output and the end of the one before).
    """
    best_c = np.full(TAIL_STARTS, -1e300)
    best_t[:] = -1.0
    best_n[:] = 0
    best_r[:] = False
    for nb in (112, 56):
        lo_t = t0b - (PREAMBLE_US + nb) * sp
        steps = int(PREAMBLE_US * sp * 4.0)  # quarter-sample steps: A ends in B's preamble
        for i in range(steps + 1):
            t0 = lo_t + 0.25 * i
            if t0 < 1.0:
                continue
            # A is the last frame output, or starts on its tail or after it.
            is_last = abs(t0 - busy[0]) <= sp
            if not is_last and t0 < busy[1] - PREAMBLE_US * sp:
                continue
            pmin, pmean, g, p2 = _preamble(c, m, t0, sp)
            cr = pmean - g
            relax = t0 < (busy[2] if is_last else busy[1])
            if relax:
                g = nl
                pmin = p2
                # The earlier frame's pulses blur this preamble: rank by A's first data
                # bits too, which lie past that frame's end (a start shifted into A's
                # data has as much contrast, but no preamble).
                cr += _data_chips(c, m, t0 + PREAMBLE_US * sp, sp, 8)[1] - nl
            if not (pmin > p.pulse_to_gap * g and pmean > p.pulse_to_noise * nl):
                continue
            k = TAIL_STARTS - 1
            if cr <= best_c[k]:
                continue
            while k > 0 and best_c[k - 1] < cr:
                best_c[k] = best_c[k - 1]
                best_t[k] = best_t[k - 1]
                best_n[k] = best_n[k - 1]
                best_r[k] = best_r[k - 1]
                k -= 1
            best_r[k] = relax
            best_c[k] = cr
            best_t[k] = t0
            best_n[k] = nb


@njit(cache=True, error_model="numpy")
def _tail_flip_candidates(kind: np.ndarray, conf: np.ndarray, nbits: int,
                          cand: np.ndarray) -> int:
    # Bits a tail recovery may flip: erasures first, then by margin; never the DF bits.
    nc = 0
    for want in (2, 1, 0):
        while nc < TAIL_FLIP_BITS:
            jb = -1
            vb = 1e300
            for j in range(5, nbits):
                if kind[j] != want:
                    continue
                used = False
                for u in range(nc):
                    if cand[u] == j:
                        used = True
                if not used and conf[j] < vb:
                    vb = conf[j]
                    jb = j
            if jb < 0:
                break
            cand[nc] = jb
            nc += 1
    return nc


@njit(cache=True, error_model="numpy")
def _tail_flips(syn: int, nbits: int, ap: bool, kind: np.ndarray, cand: np.ndarray, nc: int,
                tabs: CrcTables, ic: IcaoTable, t_s: float) -> tuple[int, int]:
    """(hits, mask): the sets of flips among cand[:nc] that clear the syndrome (address/
    parity: only erasures flip, and the address left must be known); one hit is a repair."""
    hits = 0
    hit = 0
    for mask in range(0 if ap else 1, 1 << nc):
        x = syn
        for u in range(nc):
            if (mask >> u) & 1:
                x ^= tabs.ebit112[cand[u]] if nbits == 112 else tabs.ebit56[cand[u]]
        if ap:
            bad = False
            for u in range(nc):
                if (mask >> u) & 1 and kind[cand[u]] != 2:
                    bad = True
            if not bad and _icao_known(ic, x, t_s):
                hits += 1
                hit = mask
        elif x == 0:
            hits += 1
            hit = mask
    return hits, hit


@njit(cache=True, error_model="numpy")
def _recover_under(c: np.ndarray, m: np.ndarray, t0b: float, lev_b: float, sp: float,
                   nl: float, p: KernelParams, tabs: CrcTables, ic: IcaoTable, t0_s: float,
                   rate_hz: float, busy: np.ndarray, out: np.ndarray, info: np.ndarray) -> int:
    """Find a frame A that ends under the preamble of frame B (start t0b), which the scan
    could not read because B's pulses garble A's last bits; returns its score.

    A's own preamble is clear of B. The best-correlated starts (_tail_starts) are sliced
    with _tail_slice, and if the CRC fails, every set of flips among the erasures and least
    certain bits is tried: exactly one set may give a clean CRC, and then the address must
    have been heard recently. A's preamble may itself lie on the tail of an earlier frame;
    such a preamble is judged as the scan judges it. info receives (start, bits flipped).
    """
    msg = np.zeros(14, np.uint8)
    conf = np.zeros(112, np.float64)
    kind = np.zeros(112, np.int64)
    cand = np.zeros(TAIL_FLIP_BITS, np.int64)
    best_t = np.empty(TAIL_STARTS)
    best_n = np.empty(TAIL_STARTS, np.int64)
    best_r = np.empty(TAIL_STARTS, np.bool_)
    _tail_starts(c, m, t0b, sp, nl, p, busy, best_t, best_n, best_r)
    for q in range(TAIL_STARTS):
        if best_t[q] < 0.0:
            break
        t0 = best_t[q]
        nbits = best_n[q]
        lev_a = _data_chips(c, m, t0 + PREAMBLE_US * sp, sp, 16)[0]
        _tail_slice(c, m, t0, nbits, lev_a, nl, t0b, lev_b, sp, p.isi, msg, conf, kind)
        df = msg[0] >> 3
        if not _valid_df(df) or (df >= 16) != (nbits == 112):
            continue
        syn = _crc_syndrome(msg, nbits // 8, tabs.crc)
        t_s = t0_s + t0 / rate_hz
        ap = not (df == 11 or df == 17 or df == 18)
        if ap and best_r[q]:
            continue  # an address alone is too weak a check for such a preamble
        if syn == 0 and not ap:
            out[:] = msg
            info[0] = t0
            info[1] = 0.0
            return S_CLEAN if df != 11 else S_CLEAN11
        nc = _tail_flip_candidates(kind, conf, nbits, cand)
        hits, hit = _tail_flips(syn, nbits, ap, kind, cand, nc, tabs, ic, t_s)
        if hits != 1:
            continue
        nfix = 0
        for u in range(nc):
            if (hit >> u) & 1:
                j = cand[u]
                msg[j >> 3] ^= np.uint8(0x80 >> (j & 7))
                nfix += 1
        if not ap and not _icao_known(ic, _icao_of(msg), t_s):
            continue
        out[:] = msg
        info[0] = t0
        info[1] = float(nfix)
        return S_AP if ap else S_SOFT
    return S_NONE


class Phases(NamedTuple):
    """Per phase of one stage-1 hit (float64/bool/int64[MAX_PHASES]): the preamble test."""

    corr: np.ndarray  # preamble correlation (pulse mean over quiet mean)
    plev: np.ndarray  # mean pulse level
    dcorr: np.ndarray  # first data bits' contrast (on a decoded frame's tail)
    okph: np.ndarray  # passed the preamble test
    relaxed: np.ndarray  # passed only with one pulse let off
    order: np.ndarray  # phases, best first
    order2: np.ndarray  # phases by dcorr
    merged: np.ndarray  # int64[2 * MAX_PHASES]
    offset: np.ndarray  # float64[MAX_PHASES]: each phase's start from s - 1 (_phase_offsets)
    edge_at: np.ndarray  # int64/float64[MAX_PHASES * N_EDGES]: each phase's preamble edges
    edge_frac: np.ndarray  # from s - 1, whole and fraction (_phase_edges)
    chip_at: np.ndarray  # int64/float64[MAX_PHASES * TABLE_EDGES]: each phase's data-chip
    chip_frac: np.ndarray  # edges from s - 1 for the hits of one binade (_chip_table)


class Slicer(NamedTuple):
    """One sliced candidate: chips, bits, margins and the frame (as sliced, as kept)."""

    msg: np.ndarray  # uint8[14]: as sliced
    work: np.ndarray  # uint8[14]: repaired or re-sliced
    chip_lo: np.ndarray  # float64[112]: first- and second-chip integrals
    chip_hi: np.ndarray
    conf: np.ndarray  # float64[112]: each bit's margin
    bits: np.ndarray  # uint8[112]: the decisions of the last look
    bits_new: np.ndarray
    fixpos: np.ndarray  # int64[2]: the bits a repair flipped
    spill: np.ndarray  # float64[2]: (0, the spill a look takes off), indexed by a decision


class StartMemo(NamedTuple):
    """The 2.0 Msps slices at whole-sample starts already judged (_try_sample_starts), by
    start modulo MEMO_STARTS: the next stage-1 hit tries mostly the same starts.

    A slice at start i0 and its judgement depend only on i0, the noise level, whether the
    hit lies on a decoded frame's tail and the recent-ICAO table; the table changes only
    when a frame is accepted, so an entry holds while the accepted count (epoch) is the
    one it was made under."""

    key: np.ndarray  # float64[MEMO_STARTS, 4]: start, epoch, noise level, tail flags
    score: np.ndarray  # int64[MEMO_STARTS, 2]: per slicer (sequence fit, levels); -1 none
    fix: np.ndarray  # int64[MEMO_STARTS, 2]: bits fixed
    msg: np.ndarray  # uint8[MEMO_STARTS, 2, 14]: the frame as judged


MEMO_STARTS = 8


class Found(NamedTuple):
    """The caller's output arrays: frames, start (samples of m), level (dBFS), bits fixed."""

    msg: np.ndarray
    pos: np.ndarray
    rssi: np.ndarray
    fix: np.ndarray


# A call passing a named tuple of arrays counts a reference to each at entry and exit
# (atomic operations): so each stage takes only the bundles it uses, and the stages run
# per candidate are inlined into demodulate (numba inline="always").


@njit(cache=True, error_model="numpy")
def _phases() -> Phases:
    return Phases(np.empty(MAX_PHASES, np.float64), np.zeros(MAX_PHASES, np.float64),
                  np.zeros(MAX_PHASES, np.float64), np.empty(MAX_PHASES, np.bool_),
                  np.zeros(MAX_PHASES, np.bool_), np.empty(MAX_PHASES, np.int64),
                  np.empty(MAX_PHASES, np.int64), np.empty(2 * MAX_PHASES, np.int64),
                  np.zeros(MAX_PHASES, np.float64), np.zeros(MAX_PHASES * N_EDGES, np.int64),
                  np.zeros(MAX_PHASES * N_EDGES, np.float64),
                  np.zeros(MAX_PHASES * TABLE_EDGES, np.int64),
                  np.zeros(MAX_PHASES * TABLE_EDGES, np.float64))


@njit(cache=True, error_model="numpy")
def _slicer() -> Slicer:
    return Slicer(np.zeros(14, np.uint8), np.zeros(14, np.uint8), np.zeros(112, np.float64),
                  np.zeros(112, np.float64), np.zeros(112, np.float64),
                  np.zeros(112, np.uint8), np.zeros(112, np.uint8), np.full(2, -1, np.int64),
                  np.zeros(2, np.float64))


@njit(cache=True, error_model="numpy")
def _start_memo() -> StartMemo:
    return StartMemo(np.full((MEMO_STARTS, 4), -1.0), np.full((MEMO_STARTS, 2), -1, np.int64),
                     np.zeros((MEMO_STARTS, 2), np.int64),
                     np.zeros((MEMO_STARTS, 2, 14), np.uint8))


@njit(cache=True, error_model="numpy", inline="always")
def _phase_t0(s: int, ph: int, n_phases: int) -> float:
    # Phase ph of a stage-1 hit at sample s: n_phases starts over [s - 1, s + 2).
    return s - 1.0 + 3.0 * ph / n_phases


@njit(cache=True, error_model="numpy")
def _phase_offsets(n_phases: int, out: np.ndarray) -> None:
    # out[ph]: the division in _phase_t0, once per call instead of once per phase tested
    # (a division heads each phase's chain of dependent operations).
    for ph in range(n_phases):
        out[ph] = 3.0 * ph / n_phases


@njit(cache=True, error_model="numpy", inline="always")
def _phase_at(s: int, ph: int, offset: np.ndarray) -> float:
    # _phase_t0(s, ph, n_phases) read from its _phase_offsets: the same float, operation for
    # operation ((s - 1.0) + 3.0 * ph / n_phases).
    return s - 1.0 + offset[np.uint64(ph)]


@njit(cache=True, error_model="numpy")
def _stage1_offsets(sp: float) -> tuple[int, int, int, int, int, int, int, int, int, int]:
    # Stage-1 pulse sample offsets: the sample at or before each pulse's start (the pulse,
    # >= 1 sample wide, covers that sample or the next one); then six samples well inside
    # the quiet parts (1.5-3.5 us and 5-8 us).
    return (int(PULSES_US[0] * sp), int(PULSES_US[1] * sp), int(PULSES_US[2] * sp),
            int(PULSES_US[3] * sp), int(round(1.9 * sp)), int(round(2.5 * sp)),
            int(round(3.1 * sp)), int(round(5.6 * sp)), int(round(6.5 * sp)),
            int(round(7.4 * sp)))


# Stage-1 codes (_stage1_codes): bit 0, the pulse sum and the first pulse pass; bit 1, the
# quiet parts are low against the pulses.
S1_PULSES = 1
S1_QUIET = 2


@njit(cache=True, error_model="numpy")
def _stage1_block(m: np.ndarray, s0: int, n: int, off: tuple, thr: float, p: KernelParams,
                  codes: np.ndarray, k0: int) -> None:
    # The stage-1 code of samples s0 .. s0+n-1 (one noise block: one threshold) into
    # codes[k0:k0+n]. No branch and unsigned indices (numba checks a signed index for
    # wrap-around), so the loop is vectorised: ~2 ns a sample instead of ~17 per sample
    # tested one by one, where each test passes at random in noise (unpredictable branches).
    one = np.uint64(1)
    o0 = np.uint64(off[0])
    o1 = np.uint64(off[1])
    o2 = np.uint64(off[2])
    o3 = np.uint64(off[3])
    g0 = np.uint64(off[4])
    g1 = np.uint64(off[5])
    g2 = np.uint64(off[6])
    g3 = np.uint64(off[7])
    g4 = np.uint64(off[8])
    g5 = np.uint64(off[9])
    sum_thr = p.stage1_sum * thr
    gap_k = p.stage1_gap * 6.0
    weak_k = p.stage1_weakest
    base = np.uint64(s0)
    kb = np.uint64(k0)
    for j in range(n):
        i = base + np.uint64(j)
        q0 = max(m[i + o0], m[i + o0 + one])
        q1 = max(m[i + o1], m[i + o1 + one])
        q2 = max(m[i + o2], m[i + o2 + one])
        q3 = max(m[i + o3], m[i + o3 + one])
        qs = q0 + q1 + q2 + q3
        gq = m[i + g0] + m[i + g1] + m[i + g2] + m[i + g3] + m[i + g4] + m[i + g5]
        weakest = min(min(q0, q1), min(q2, q3))
        pulses = (not qs < sum_thr) & (not q0 < thr)
        # The quiet parts low against the pulses' mean and against the weakest pulse: in
        # another frame's data the six samples hold about half its pulses, and one of the
        # four pulse samples often falls on a chip without one.
        quiet = (not gq * 4.0 > gap_k * qs) & (not gq * weak_k > 6.0 * weakest)
        codes[kb + np.uint64(j)] = np.uint8(pulses) | (np.uint8(quiet) << np.uint8(1))


@njit(cache=True, error_model="numpy")
def _stage1_codes(m: np.ndarray, start: int, last: int, off: tuple, noise: np.ndarray,
                  p: KernelParams) -> np.ndarray:
    """Stage 1 of every sample in [start, last) at once: codes[s - start] (S1_PULSES,
    S1_QUIET), the threshold stage1_k noise means of the sample's noise block."""
    codes = np.zeros(max(last - start, 0), np.uint8)
    s = start
    while s < last:
        b = s // NOISE_BLOCK
        e = min(last, (b + 1) * NOISE_BLOCK)
        _stage1_block(m, s, e - s, off, p.stage1_k * noise[b], p, codes, s - start)
        s = e
    return codes


@njit(cache=True, error_model="numpy", inline="always")
def _stage1(codes: np.ndarray, k: int, on_tail: bool) -> bool:
    # The four pulses (each the larger of two samples) must sum to stage1_sum times the
    # threshold, the first must clear it, and (unless on a decoded frame's tail, whose
    # pulses fill them) the six quiet-part samples must be low against the pulses' mean
    # and their weakest: this stops most hits inside other frames' data. ~3 % of noise
    # samples pass.
    c = codes[np.uint64(k)]  # (k >= 0: unsigned, no wrap-around of a negative index)
    return (c & S1_PULSES) != 0 and (on_tail or (c & S1_QUIET) != 0)


@njit(cache=True, error_model="numpy", inline="always")
def _next_hit(codes: np.ndarray, k: int, lim: int) -> int:
    # The first k' in [k, lim) whose stage-1 code passes off a frame's tail (pulses and
    # quiet parts), else lim. Its branch is taken for ~97 % of noise samples (predictable);
    # testing the pulse bit first, as on a tail, is a coin toss in noise (46 % pass it).
    # (k >= 0: read unsigned, with no wrap-around of a negative index in the loop.)
    while k < lim and codes[np.uint64(k)] != S1_PULSES | S1_QUIET:
        k += 1
    return k


PULSE_SUM_J0 = -1  # the first sample a phase's pulses may touch, from the hit (_phase_t0)


@njit(cache=True, error_model="numpy")
def _pulse_weights(sp: float, n_phases: int) -> np.ndarray:
    """w[j * MAX_PHASES + ph]: how much of sample s + PULSE_SUM_J0 + j lies in the four
    pulse windows of phase ph of a hit at s (0 for ph >= n_phases), so that the phase's
    four pulse integrals sum to the dot product of those weights and samples (in exact
    arithmetic).

    The phases start at fixed offsets from the whole sample s (_phase_t0): the same
    weights hold for every hit.
    """
    half = 0.5 * sp
    end = _phase_t0(0, n_phases - 1, n_phases) + PULSES_US[3] * sp + half
    w = np.zeros((int(math.ceil(end)) - PULSE_SUM_J0 + 1, MAX_PHASES), np.float64)
    for ph in range(n_phases):
        t0 = _phase_t0(0, ph, n_phases)
        for a in range(4):
            x0 = t0 + PULSES_US[a] * sp
            x1 = x0 + half
            for j in range(int(math.floor(x0)), int(math.ceil(x1))):
                w[j - PULSE_SUM_J0, ph] += max(0.0, min(x1, j + 1.0) - max(x0, float(j)))
    return w.astype(np.float32).ravel()


@njit(cache=True, error_model="numpy")
def _pulse_sum_slack(m: np.ndarray, sp: float, n_weights: int) -> tuple[float, float]:
    """(relative, absolute) slack of the pulse-sum bound (_pulse_sum_passes) against the
    preamble test's own arithmetic; (-1, 0) when m is not finite (no bound then).

    The bound is a float32 dot product of non-negative terms: within (n + 2) * 2^-24 of
    the exact pulse sum, relative. The preamble test reads the running sum c (float64):
    within a window it is off by the roundings of its own few steps, each under
    ulp(max |c|) <= (m.size * max |m|) * 2^-52, and its window edges by the rounding of
    s + offset, under (m.size + 1024) * 2^-53 samples, each costing at most max |m|.
    Both are taken 4-8 times over.
    """
    bits = m.view(np.uint32)
    top = np.uint32(0)
    for i in range(bits.size):
        top = max(top, bits[i] & np.uint32(0x7FFFFFFF))  # |m| as bits (no branch)
    if top >= np.uint32(0x7F800000):  # inf or NaN
        return -1.0, 0.0
    mmax = float(np.array([top], np.uint32).view(np.float32)[0])
    n = float(m.size)
    per_edge = (0.5 * sp + 8.0) * n * mmax * 2.0 ** -50 + mmax * (n + 1024.0) * 2.0 ** -50
    return (n_weights + 8.0) * 2.0 ** -23 + 1e-9, 8.0 * per_edge


PULSE_SUM_GATE = 9.0  # stage 1's four pulse samples sum under this many noise means: bound first


@njit(cache=True, error_model="numpy", inline="always")
def _stage1_pulses(m: np.ndarray, s: int, off: tuple) -> float:
    # Stage 1's four pulse samples at s (each the larger of two), summed.
    return (max(m[s + off[0]], m[s + off[0] + 1]) + max(m[s + off[1]], m[s + off[1] + 1])
            + max(m[s + off[2]], m[s + off[2] + 1]) + max(m[s + off[3]], m[s + off[3] + 1]))


@njit(cache=True, error_model="numpy", inline="always")
def _pulse_sum_passes(m: np.ndarray, s: int, w: np.ndarray, acc: np.ndarray,
                      lim: float) -> bool:
    # Whether the four pulses of any phase of the hit at s may sum over lim (a bound,
    # _pulse_weights, w flat by rows): the samples from s + PULSE_SUM_J0 times w's rows,
    # accumulated by phase. No branch and unsigned indices, and the phase loops run to
    # acc.size (not a constant, which LLVM unrolls before it can vectorise them).
    nph = acc.size
    for ph in range(nph):
        acc[ph] = np.float32(0.0)
    base = np.uint64(s + PULSE_SUM_J0)
    for j in range(w.size // nph):
        v = m[base + np.uint64(j)]
        row = np.uint64(j * nph)
        for ph in range(nph):
            acc[np.uint64(ph)] += w[row + np.uint64(ph)] * v
    above = False
    for ph in range(nph):
        above |= acc[ph] > lim
    return above


COARSE_STEP = 4  # the coarse test tries every COARSE_STEP-th phase


@njit(cache=True, error_model="numpy", inline="always")
def _split_edge(x: float, at: np.ndarray, frac: np.ndarray, j: int, origin: int = 0) -> None:
    # Edge j at x >= 0 samples: its whole sample from origin into at[j], the rest
    # (0 <= frac < 1) into frac[j], as _cum splits it (int(x), x - int(x)) (_phase_edges,
    # _chip_edges, _chip_table; read back by _edge_at).
    i = int(x)
    at[j] = i - origin
    frac[j] = x - i


@njit(cache=True, error_model="numpy")
def _phase_edges(sp: float, offset: np.ndarray, n_phases: int, at: np.ndarray,
                 frac: np.ndarray) -> None:
    """Edge k of phase ph of a hit at sample s lies at s - 1 + at[j] + frac[j] (at whole,
    0 <= frac < 1), j = ph * N_EDGES + k.

    The phases start at fixed offsets from the whole sample s - 1 (_phase_offsets), so the
    split of every edge into a whole sample and a fraction is the same for every hit: made
    once per call, not with a float-to-int conversion and back at each of the 9 edges of
    each phase tested. (The fraction is that of offset + edge, not of s - 1 + offset +
    edge: the same within a rounding of the latter, ~1e-10 sample.)
    """
    for ph in range(n_phases):
        for k in range(N_EDGES):
            _split_edge(offset[ph] + PREAMBLE_EDGES_US[k] * sp, at, frac, ph * N_EDGES + k)


@njit(cache=True, error_model="numpy", inline="always")
def _edge_at(c: np.ndarray, m: np.ndarray, b: int, at: np.ndarray, frac: np.ndarray,
             j: int) -> float:
    # Running integral of m up to edge j of a table of edges from whole sample b (the
    # phases of a hit at b + 1, _phase_edges; the data chips of a start at b, _chip_edges;
    # b + at[j] >= 0, so read unsigned as in _cum).
    uj = np.uint64(j)
    u = np.uint64(b + at[uj])
    return c[u] + frac[uj] * m[u]


@njit(cache=True, error_model="numpy", inline="always")
def _windows_at(c: np.ndarray, m: np.ndarray, b: int, at: np.ndarray, frac: np.ndarray,
                j: int) -> tuple[float, float, float, float, float]:
    # The four pulse integrals and the whole preamble's of the phase whose edges start at j
    # (_phase_edges) of a hit at b + 1 (pulse a: edges 2a, 2a + 1; the preamble: the first
    # to the last).
    e0 = _edge_at(c, m, b, at, frac, j)
    pa = _edge_at(c, m, b, at, frac, j + 1) - e0
    pb = _edge_at(c, m, b, at, frac, j + 3) - _edge_at(c, m, b, at, frac, j + 2)
    pc = _edge_at(c, m, b, at, frac, j + 5) - _edge_at(c, m, b, at, frac, j + 4)
    pd = _edge_at(c, m, b, at, frac, j + 7) - _edge_at(c, m, b, at, frac, j + 6)
    return pa, pb, pc, pd, _edge_at(c, m, b, at, frac, j + N_EDGES - 1) - e0


@njit(cache=True, error_model="numpy", inline="always")
def _preamble_at(c: np.ndarray, m: np.ndarray, b: int, at: np.ndarray, frac: np.ndarray,
                 j: int, sp: float) -> tuple[float, float, float, float]:
    # _preamble of the phase whose edges start at j (_phase_edges) of a hit at b + 1.
    pa, pb, pc, pd, span = _windows_at(c, m, b, at, frac, j)
    return _preamble_levels(pa, pb, pc, pd, span, sp)


@njit(cache=True, error_model="numpy")
def _coarse_phases(c: np.ndarray, m: np.ndarray, s: int, sp: float, nl: float,
                   p: KernelParams, at: np.ndarray, frac: np.ndarray) -> bool:
    # Most hits are noise: a quarter of the phases with thresholds eased by `coarse` must
    # show a preamble before all are tested (the tests are smooth in the phase, so a
    # passing phase has a passing neighbour). The test of _preamble, from the edges of
    # _phase_edges, and with its divisions multiplied out: weakest pulse / half over
    # k * quiet / (QUIET_US sp) is weakest pulse * QUIET_US sp over k * half * quiet, and
    # the pulse sum / (4 half) over k * nl is the pulse sum over 4 half k nl.
    half = 0.5 * sp
    quiet_len = QUIET_US * sp
    gap_k = p.coarse * p.pulse_to_gap * half
    level = p.coarse * p.pulse_to_noise * nl * (len(PULSES_US) * half)
    # (half: a pulse's width in samples, as _preamble takes it)
    b = s - 1
    for ph in range(0, p.n_phases, COARSE_STEP):
        j = ph * N_EDGES
        if b + at[np.uint64(j)] < 0:  # the phase starts before the buffer
            continue
        pa, pb, pc, pd, span = _windows_at(c, m, b, at, frac, j)
        pulses = pa + pb + pc + pd
        quiet = span - pulses
        weakest = min(min(pa, pb), min(pc, pd))
        if weakest * quiet_len > gap_k * quiet and pulses > level:
            return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _rank_contrast(c: np.ndarray, m: np.ndarray, b: int, at: np.ndarray, frac: np.ndarray,
                   j0: int, sp: float) -> float:
    # _data_chips(c, m, a, sp, RANK_BITS)[1] of the phase whose ranking edges start at j0
    # of the chip table (_chip_table): the same integrals from the same floats.
    con = 0.0
    for j in range(RANK_BITS):
        e = j0 + 3 * j
        f0 = _edge_at(c, m, b, at, frac, e)
        fm = _edge_at(c, m, b, at, frac, e + 1)
        lo = fm - f0
        hi = _edge_at(c, m, b, at, frac, e + 2) - fm
        con += abs(lo - hi)
    return con / (RANK_BITS * (0.5 * sp))


@njit(cache=True, error_model="numpy", inline="always")
def _score_phases(c: np.ndarray, m: np.ndarray, s: int, sp: float, nl: float,
                  busy_end: float, soft_lo: float, soft_hi: float, p: KernelParams,
                  pt: Phases, tab: bool) -> bool:
    """Test the preamble at every phase of the hit at s; True if any passes (each
    phase's okph, corr, plev, relaxed and dcorr are set; tab: pt's chip table holds s)."""
    okph = pt.okph
    relaxed = pt.relaxed
    corr = pt.corr
    plev = pt.plev
    dcorr = pt.dcorr
    any_ok = False
    for ph in range(p.n_phases):
        t0 = _phase_at(s, ph, pt.offset)
        okph[ph] = False
        relaxed[ph] = False
        corr[ph] = -1e30
        if t0 < 0.0:
            continue
        pmin, pmean, g, p2 = _preamble_at(c, m, s - 1, pt.edge_at, pt.edge_frac,
                                          ph * N_EDGES, sp)
        if t0 < busy_end or soft_lo <= t0 < soft_hi:
            # This preamble lies on the tail of the frame just decoded, whose pulses fill
            # its quiet parts: judge it against the noise instead (CRC decides), and let
            # one pulse be cancelled by a pulse of that frame (opposite phase).
            ph_tail = True
            g = nl
            if pmin <= p.pulse_to_gap * g:
                relaxed[ph] = True
            pmin = p2
        else:
            ph_tail = False
        corr[ph] = pmean - g
        plev[ph] = pmean
        dcorr[ph] = -1e30
        if pmin > p.pulse_to_gap * g and pmean > p.pulse_to_noise * nl:
            okph[ph] = True
            any_ok = True
            if ph_tail and p.rank_data:
                # The preamble is blurred by the frame before; rank phases by how cleanly
                # the first data bits (after that frame) slice instead.
                if tab:
                    dcorr[ph] = _rank_contrast(c, m, s - 1, pt.chip_at, pt.chip_frac,
                                               ph * TABLE_EDGES + CHIP_EDGES, sp)
                else:
                    dcorr[ph] = _data_chips(c, m, t0 + PREAMBLE_US * sp, sp, RANK_BITS)[1]
    return any_ok


@njit(cache=True, error_model="numpy", inline="always")
def _rank_passing(corr: np.ndarray, okph: np.ndarray, order: np.ndarray, n: int) -> None:
    # order: the passing phases by descending corr (ties in phase order), then the others.
    # Only passing phases are ever sliced, so only they are sorted: the same order of
    # them as _rank over all n (a stable sort), for a fraction of the moves.
    k = 0
    for ph in range(n):
        if okph[ph]:
            v = corr[ph]
            j = k - 1
            while j >= 0 and corr[order[j]] < v:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = ph
            k += 1
    for ph in range(n):
        if not okph[ph]:
            order[k] = ph
            k += 1


@njit(cache=True, error_model="numpy", inline="always")
def _rank_phases(pt: Phases, n_phases: int, by_data: bool) -> None:
    # order: phases by preamble correlation; with by_data (on a decoded frame's tail)
    # alternated with the best by data contrast.
    order = pt.order
    order2 = pt.order2
    merged = pt.merged
    if not by_data:
        _rank_passing(pt.corr, pt.okph, order, n_phases)
        return
    _rank(pt.corr, order, n_phases)
    _rank(pt.dcorr, order2, n_phases)
    k = 0
    seen = np.uint64(0)  # bit ph: phase ph is in merged (n_phases <= 64)
    for i in range(n_phases):
        for ph in (order[i], order2[i]):
            bit = np.uint64(1) << np.uint64(ph)
            if not seen & bit:
                seen |= bit
                merged[k] = ph
                k += 1
    for i in range(n_phases):
        order[i] = merged[i]


@njit(cache=True, error_model="numpy")
def _chip_table(sp: float, offset: np.ndarray, n_phases: int, b: int, at: np.ndarray,
                frac: np.ndarray) -> tuple[int, int, int]:
    """The slicer's chip edges (_slice_phase) of every phase of the hits at s = b + 1 for
    every b of b's binade [lo, top) = [2**k, 2**(k + 1)) that they fit, as whole samples
    from b and fractions; returns (lo, top, hi): they hold for b in [lo, hi), and for b in
    [hi, top) the slicer adds as before.

    _slice_phase steps from edge to edge by float additions (a + half, a + sp, a += sp), so
    each edge carries the rounding of those additions at its magnitude. Within one binade
    the floats are an evenly spaced grid on which every whole number lies, so adding a
    whole number to each operand shifts each rounded result by that number exactly: every
    edge of a start b + x is b plus the edge of x computed from 2**k. The table holds those
    from 2**k for the starts whose every edge stays below 2**(k + 1); each edge then splits
    into a whole sample and a fraction once per binade, and each is the float the additions
    give, bit for bit.
    """
    k = 0
    while (1 << (k + 1)) <= b:
        k += 1
    lo = 1 << k
    half = 0.5 * sp
    last = 0.0
    for ph in range(n_phases):
        a = (lo + offset[ph]) + PREAMBLE_US * sp  # as _try_phases and _slice_phase from lo
        j = ph * TABLE_EDGES
        a0 = a
        _split_edge(a, at, frac, j, lo)
        for bit in range(112):
            _split_edge(a + half, at, frac, j + 1 + 2 * bit, lo)
            a += sp
            _split_edge(a, at, frac, j + 2 + 2 * bit, lo)
        last = max(last, a - lo)
        for bit in range(RANK_BITS):  # _data_chips from a0
            x = a0 + bit * sp
            k3 = j + CHIP_EDGES + 3 * bit
            _split_edge(x, at, frac, k3, lo)
            _split_edge(x + half, at, frac, k3 + 1, lo)
            _split_edge(x + sp, at, frac, k3 + 2, lo)
    top = 1 << (k + 1)
    return lo, top, max(lo, top - int(last) - 2)


@njit(cache=True, error_model="numpy", inline="always")
def _slice_phase(c: np.ndarray, m: np.ndarray, t0: float, sp: float, df_spill: float,
                 fix_df: bool, chip_lo: np.ndarray, chip_hi: np.ndarray,
                 msg: np.ndarray, tab: bool, b: int, at: np.ndarray, frac: np.ndarray,
                 j0: int) -> int:
    """Slice the frame starting at t0 chip against chip into msg (chip integrals into
    chip_lo/chip_hi); returns nbits, 0 if the DF is not Mode S.

    With tab, its edges are read from its phase's row of the chip table instead (at and
    frac from j0, whole samples from b, the hit's s - 1: _chip_table), the same floats the
    additions give.
    With fix_df a DF that is not Mode S goes on if, with the neighbours' spill (df_spill)
    taken off, it is 11, 17 or 18 (a spill look must then make it clean).
    """
    half = 0.5 * sp
    a = t0 + PREAMBLE_US * sp
    nbits = 112
    fa = _edge_at(c, m, b, at, frac, j0) if tab else _cum(c, m, a)
    for byte in range(14):
        v = 0
        for k in range(8):
            if tab:
                e = j0 + 1 + 2 * (byte * 8 + k)
                fm = _edge_at(c, m, b, at, frac, e)
                fb = _edge_at(c, m, b, at, frac, e + 1)
            else:
                fm = _cum(c, m, a + half)
                fb = _cum(c, m, a + sp)
            lo = fm - fa
            hi = fb - fm
            fa = fb
            chip_lo[byte * 8 + k] = lo
            chip_hi[byte * 8 + k] = hi
            v = (v << 1) | (1 if lo > hi else 0)
            a += sp
        msg[byte] = v
        if byte == 0:
            df = v >> 3
            if not _valid_df(df) and fix_df:
                df = _df_without_spill(chip_lo, chip_hi, df_spill)
                if not (df == 11 or df == 17 or df == 18):
                    return 0
            elif not _valid_df(df):
                return 0
            if df < 16:
                nbits = 56
        if byte == 6 and nbits == 56:
            break
    return nbits


@njit(cache=True, error_model="numpy", inline="always")
def _spill_look(w: Slicer, nbits: int, spill: float) -> None:
    # Re-slice with the neighbours' spill taken off (the last look's decisions stand for
    # the neighbours) into w.work, w.conf and w.bits (in place: the last look's decision
    # of the bit before is kept aside before it is overwritten).
    #
    # The neighbours' decisions are random bits: what each chip loses is read from
    # w.spill = (0, spill) indexed by the decision, not chosen by a branch (LLVM kept two
    # branches a bit, each mispredicted half the time). x - 0.0 is x, so every chip, bit and
    # margin is the one the branches gave, for any spill (inf and NaN too).
    chip_lo = w.chip_lo
    chip_hi = w.chip_hi
    bits = w.bits
    conf = w.conf
    work = w.work
    take = w.spill
    take[0] = 0.0
    take[1] = spill
    one = np.uint64(1)
    last = np.uint64(nbits - 1)
    before = np.uint64(0)  # 1: the last look's decision of bit j - 1 was 0 (none before bit 0)
    nxt = np.uint64(bits[0])  # the last look's decision of bit j (then j + 1; 0 past the end)
    for byte in range(nbits >> 3):  # (nbits is 56 or 112)
        v = np.uint8(0)
        for k in range(8):
            j = np.uint64(byte * 8 + k)
            cur = nxt
            nxt = np.uint64(bits[min(j + one, last)]) & np.uint64(j < last)
            lo = chip_lo[j] - take[before]
            hi = chip_hi[j] - take[nxt]
            b = lo > hi
            before = one - cur
            bits[j] = b
            conf[j] = abs(lo - hi)
            v = (v << np.uint8(1)) | np.uint8(b)
        work[byte] = v


@njit(cache=True, error_model="numpy", inline="always")
def _judge_phase(w: Slicer, nbits: int, lev: float, relaxed: bool, weak: bool, sp: float,
                 t_s: float, p: KernelParams, tabs: CrcTables,
                 ic: IcaoTable) -> tuple[int, int]:
    """Score the phase sliced into w.msg (the frame as kept goes to w.work); returns
    (score, bits fixed). weak: faint or on a decoded frame's tail, where a repair must
    flip an uncertain bit; relaxed: an address alone is too weak a check."""
    chip_lo = w.chip_lo
    chip_hi = w.chip_hi
    bits = w.bits
    conf = w.conf
    work = w.work
    msg = w.msg
    fixpos = w.fixpos
    for j in range(nbits):
        lo = chip_lo[j]
        hi = chip_hi[j]
        bits[j] = 1 if lo > hi else 0
        conf[j] = abs(lo - hi)
    for k in range(14):
        work[k] = msg[k]
    sc, fix = _score(work, tabs, ic, t_s, fixpos)
    if fix > 0 and weak and not _weak_bits(conf, nbits, fixpos, p.repair_rank):
        sc = S_NONE
        fix = 0
    look = 0
    while sc == S_NONE and p.isi > 0.0 and look < p.n_looks:
        # Another look with the neighbours' spill taken off: a pulse leaks into the next
        # chip through the receiver filter, which at 1.2 samples a chip can outweigh noise.
        look += 1
        _spill_look(w, nbits, p.isi * lev * (0.5 * sp))
        ndf = work[0] >> 3
        redf = ndf != (msg[0] >> 3)
        # A new DF (spill had flipped a DF bit) stands only on a clean CRC, and only one
        # with a CRC of its own and of the same length.
        if redf and not ((nbits == 112 and (ndf == 17 or ndf == 18))
                         or (nbits == 56 and ndf == 11)):
            break
        sc, fix = _score(work, tabs, ic, t_s, fixpos)
        if fix > 0 and weak and not _weak_bits(conf, nbits, fixpos, p.repair_rank):
            sc = S_NONE
            fix = 0
        if redf and sc < S_CLEAN11:
            sc = S_NONE
            break
    if sc == S_IID:
        sc, fix = _iid_or_error(work, nbits, conf, tabs.crc, fixpos, p.repair_rank)
    if relaxed and (sc == S_AP or sc == S_IID):
        sc = S_NONE  # an address alone is too weak a check for such a preamble
    if sc == S_NONE and p.soft_bits > 0:
        sc, fix = _soft_repair(msg, chip_lo, chip_hi, nbits, p.soft_bits, work, tabs,
                               ic, t_s)
    return sc, fix


@njit(cache=True, error_model="numpy", inline="always")
def _try_phases(c: np.ndarray, m: np.ndarray, s: int, sp: float, nl: float, on_tail: bool,
                t0_s: float, rate_hz: float, p: KernelParams, tabs: CrcTables, ic: IcaoTable,
                pt: Phases, w: Slicer, best: np.ndarray,
                tab: bool) -> tuple[int, int, float, int, float, float]:
    """Slice and score the best-ranked passing phases (the best frame goes to best;
    tab: the slicer reads its edges from pt's chip table, which holds them for s).

    Returns (score, bits fixed, start) of the best, and (length, start, level) of the
    best-ranked phase with a Mode S DF (length 0: none).
    """
    order = pt.order
    okph = pt.okph
    plev = pt.plev
    relaxed = pt.relaxed
    work = w.work
    best_score = S_NONE
    best_fix = 0
    best_t0 = 0.0
    f_nb = 0
    f_t0 = 0.0
    f_lev = 0.0
    # On a decoded frame's tail most hits are its own pulses: try fewer.
    limit = min(p.n_decode, 8) if on_tail else p.n_decode
    fix_df = p.isi > 0.0 and p.n_looks > 0
    half = 0.5 * sp
    tried = 0
    for oi in range(p.n_phases):
        ph = order[oi]
        if not okph[ph]:
            continue
        if tried >= limit:
            break
        t0 = _phase_at(s, ph, pt.offset)
        tried += 1
        nbits = _slice_phase(c, m, t0, sp, p.isi * plev[ph] * half, fix_df, w.chip_lo,
                             w.chip_hi, w.msg, tab, s - 1, pt.chip_at, pt.chip_frac,
                             ph * TABLE_EDGES)
        if nbits == 0:
            continue
        t_s = t0_s + (t0 / rate_hz)
        if f_nb == 0:
            f_nb = nbits
            f_t0 = t0
            f_lev = plev[ph]
        weak = plev[ph] < p.repair_snr * nl or on_tail
        sc, fix = _judge_phase(w, nbits, plev[ph], relaxed[ph], weak, sp, t_s, p, tabs, ic)
        if sc > best_score:
            best_score = sc
            best_fix = fix
            best_t0 = t0
            best[:] = work
            if sc == S_CLEAN:
                break
    return best_score, best_fix, best_t0, f_nb, f_t0, f_lev


@njit(cache=True, error_model="numpy", inline="always")
def _try_sample_starts(m: np.ndarray, s: int, nl: float, busy_end: float, on_tail: bool,
                       t0_s: float, rate_hz: float, p: KernelParams, tabs: CrcTables,
                       ic: IcaoTable, pt: Phases, w: Slicer, back: np.ndarray,
                       seq: np.ndarray, memo: StartMemo, epoch: int, best: np.ndarray,
                       best_score: int, best_fix: int,
                       best_t0: float) -> tuple[int, int, float]:
    """2 Msps: slice at the three sample starts around the best phase by sequence fit
    (_slice_mlse) and by levels (_slice_aligned); returns the best (score, fixed, start).

    A frame starting near a sample instant has two-sample half-level pulses, which tie
    every phase near it; so when the phases gave nothing or only a repaired or IID frame
    (those may be the tie's wrong bits). A start judged for an earlier hit under the same
    epoch (accepted count) is taken from memo, not sliced again.
    """
    n = m.size
    tc = -1.0
    for oi in range(p.n_phases):
        if pt.okph[pt.order[oi]]:
            tc = _phase_at(s, pt.order[oi], pt.offset)
            break
    for i0 in (int(math.floor(tc)), int(math.floor(tc)) + 1, int(math.floor(tc)) - 1):
        if tc < 0.0 or i0 < 0 or i0 + 16 + 226 >= n:
            continue
        h = max(max(m[i0] + m[i0 + 7], m[i0 + 4] + m[i0 + 11]), m[i0 + 1] + m[i0 + 8]) * 0.5
        quiet = (m[i0 + 5] + m[i0 + 6] + m[i0 + 12] + m[i0 + 13] + m[i0 + 14]
                 + m[i0 + 15]) / 6.0
        # (On a decoded frame's tail its pulses fill the gaps; a failed candidate's tail
        # is no reason to drop the test.)
        if h < p.pulse_to_noise * nl or (s >= busy_end and quiet > 0.5 * h):
            continue
        slot = i0 % MEMO_STARTS
        flags = (2.0 if on_tail else 0.0) + (1.0 if s >= busy_end else 0.0)
        key = memo.key
        if not (key[slot, 0] == i0 and key[slot, 1] == epoch and key[slot, 2] == nl
                and key[slot, 3] == flags):
            key[slot, 0] = i0
            key[slot, 1] = epoch
            key[slot, 2] = nl
            key[slot, 3] = flags
            memo.score[slot, 0] = -1
            memo.score[slot, 1] = -1
        for how in range(2):
            if memo.score[slot, how] >= 0:
                sc = memo.score[slot, how]
                if sc > best_score:
                    best_score = sc
                    best_fix = memo.fix[slot, how]
                    best_t0 = float(i0)
                    best[:] = memo.msg[slot, how]
                    break
                continue
            # The sequence fit, then the level slicer (exact for unfiltered pulses).
            if how == 0:
                anb = _slice_mlse(m, i0, w.work, back, seq)
            else:
                anb = _slice_aligned(m, i0, w.work, w.conf)
            if anb == 0:
                memo.score[slot, how] = S_NONE
                memo.fix[slot, how] = 0
                continue
            t_s = t0_s + (i0 / rate_hz)
            sc, fix = _score(w.work, tabs, ic, t_s, w.fixpos)
            weak = h < p.repair_snr * nl or on_tail
            if fix > 0 and weak and how == 0:
                _mlse_margins(m, i0, seq, anb, w.conf)
            if fix > 0 and weak and not _weak_bits(w.conf, anb, w.fixpos, p.repair_rank):
                sc = S_NONE
                fix = 0
            if on_tail and (sc == S_AP or sc == S_IID):
                sc = S_NONE  # no preamble test here: an address alone is too weak
            memo.score[slot, how] = sc
            memo.fix[slot, how] = fix
            memo.msg[slot, how, :] = w.work
            if sc > best_score:
                best_score = sc
                best_fix = fix
                best_t0 = float(i0)
                best[:] = w.work
                break
    return best_score, best_fix, best_t0


@njit(cache=True, error_model="numpy")
def _put(out: Found, k: int, msg: np.ndarray, t0: float, fix: int, rssi: float) -> None:
    out.msg[k, :] = msg
    out.pos[k] = t0
    out.fix[k] = fix
    out.rssi[k] = rssi


@njit(cache=True, error_model="numpy")
def _recover_chain(c: np.ndarray, m: np.ndarray, t0b: float, sp: float, nl: float,
                   t0_s: float, rate_hz: float, p: KernelParams, tabs: CrcTables,
                   ic: IcaoTable, out: Found, stats: np.ndarray, nout: int,
                   last_idx: int, last_end: float, last_score: int,
                   prev_end: float) -> tuple[int, int]:
    """Frames ending under the preamble of the frame just decoded at t0b (a chain, up to
    three deep); returns (nout, score of the last frame output).

    Their last bits are garbled, so the scan failed them or read them weakly (a DF11 with
    a false interrogator code). Unless a clean frame was output there, each is looked for
    with its successor's pulses known (_recover_under); one found so replaces the scan's
    reading of it. (A frame output by the previous call cannot be replaced: leave it.)
    """
    maxout = out.pos.size
    rec_msg = np.zeros(14, np.uint8)
    rec_info = np.zeros(2, np.float64)
    busy = np.zeros(3, np.float64)
    cur_t0 = t0b
    cur_lev = _data_chips(c, m, t0b + PREAMBLE_US * sp, sp, 16)[0]
    busy[0] = out.pos[last_idx] if last_idx >= 0 else -1e300
    busy[1] = last_end
    busy[2] = prev_end
    for _depth in range(3):
        if nout >= maxout or (last_end > cur_t0 and (last_score >= S_CLEAN11
                                                     or last_idx < 0)):
            break
        if not _lit_before(m, cur_t0, sp, nl):
            break  # no frame's data just before this preamble: nothing ends under it
        rs = _recover_under(c, m, cur_t0, cur_lev, sp, nl, p, tabs, ic, t0_s, rate_hz,
                            busy, rec_msg, rec_info)
        if rs == S_NONE:
            break
        ra = rec_info[0]
        same = last_idx >= 0 and abs(out.pos[last_idx] - ra) < 2.0 * sp
        if same and (last_score >= S_CLEAN11 or (rs < S_CLEAN11 and (
                last_score == S_FIX1 or last_score == S_FIX2))):
            break  # a clean frame, or a CRC repair by the scan, stands
        _put(out, last_idx if same else nout, rec_msg, ra, int(rec_info[1]),
             _power_db(m, int(ra + PREAMBLE_US * sp), int(cur_t0)))
        if rec_info[1] > 0:
            stats[2] += 1
        if rs >= S_CLEAN11:
            _learn_icao(ic, rec_msg, t0_s + ra / rate_hz)
        if same:
            last_score = rs
            break
        nout += 1
        stats[1] += 1
        cur_t0 = ra
        cur_lev = _data_chips(c, m, ra + PREAMBLE_US * sp, sp, 16)[0]
    return nout, last_score


_PARAMS = typeof(DemodParams().kernel())


@njit(types.UniTuple(_INT, 2)(
    _F32, _F64, _INT, _INT, _FLT, _F32, _FLT, _FLT, _PARAMS,  # m .. params
    _U32, _I16_2, _U32, _I16_2, _U32, _I16_2, types.boolean, _U32,  # repair and CRC tables
    _I64, _F64, _FLT, _U32, _U32,  # ICAO filter, single-bit syndromes
    _U8_2, _F64, _F64, _I64, _I64, _F64),  # out_*, stats, carry
    cache=True, nogil=True, error_model="numpy")
def demodulate(m, c, start, stop, sp, noise, t0_s, rate_hz, params,
               syn1_112, pos1_112, syn1_56, pos1_56, syn2, pos2, use2,
               crc_table, keys, times, ttl, ebit112, ebit56,
               out_msg, out_pos, out_rssi, out_fix, stats, carry):
    """Find frames whose preamble starts in m[start:stop]; return (count, next_start).

    m must extend past `stop` by one long frame; c is its running sum (RunningSum.of).
    noise holds per-NOISE_BLOCK noise means. params is a KernelParams
    (DemodParams.kernel()). keys/times are the recent-ICAO table, updated in place. stats
    (int64[4]) accumulates preambles, accepted, repaired and stage-1 hits. Frame starts go
    to out_pos (samples of m). carry (float64[2]) is the end (samples of m) and score of
    the last frame output, in from the previous call and out for the next.

    Per sample: stage 1 (_stage1), the coarse phase test (_coarse_phases),
    the preamble at every phase (_score_phases, _rank_phases), slicing and scoring of the
    best phases (_try_phases), at 2 Msps the sample-aligned slicers (_try_sample_starts);
    after a frame, the frames under its preamble (_recover_chain).
    """
    p = params
    # Every array is used through a borrowed view (no reference counting: adsb.decode.
    # borrow); the arguments outlive the call, the scratch arrays' owners are kept to its end.
    m = borrowed(m)
    c = borrowed(c)
    noise = borrowed(noise)
    stats = borrowed(stats)
    tabs = borrowed(CrcTables(syn1_112, pos1_112, syn1_56, pos1_56, syn2, pos2, use2,
                              crc_table, ebit112, ebit56))
    ic = borrowed(IcaoTable(keys, times, ttl))
    out = borrowed(Found(out_msg, out_pos, out_rssi, out_fix))
    pt_own = _phases()
    w_own = _slicer()
    best_own = np.zeros(14, np.uint8)
    back_own = np.zeros((112, 2), np.int64)  # the sequence fit's back-pointers and bits
    seq_own = np.zeros(112, np.int64)
    memo_own = _start_memo()
    _phase_offsets(p.n_phases, pt_own.offset)
    _phase_edges(sp, pt_own.offset, p.n_phases, pt_own.edge_at, pt_own.edge_frac)
    pt = borrowed(pt_own)
    w = borrowed(w_own)
    best = borrowed(best_own)
    back = borrowed(back_own)
    seq = borrowed(seq_own)
    memo = borrowed(memo_own)
    off = _stage1_offsets(sp)
    maxout = out_pos.size
    nout = 0
    # The last frame output: a frame under this one's preamble may be it, read wrong.
    last_idx = -1
    last_end = carry[0]
    last_score = int(carry[1])
    prev_end = -1e300
    busy_end = -1.0  # end of the last decoded frame (samples of m)
    # The last 8 us of a strong candidate that failed: a frame starting there garbles its
    # tail, so such a preamble is judged as one on a decoded frame's tail.
    soft_lo = -1.0
    soft_hi = -1.0
    s = start
    last = min(stop, m.size - int((PREAMBLE_US + 112.0) * sp) - 3)
    s1_own = _stage1_codes(m, start, last, off, noise, p)
    s1 = borrowed(s1_own)
    # A preamble passes at a phase only if its mean pulse is over pulse_to_noise noise
    # means (on a frame's tail too): the pulse-sum bound over all phases at once rejects
    # ~93 % of noise hits before the coarse and phase tests, and only hits those reject.
    pw_own = _pulse_weights(sp, p.n_phases)
    acc_own = np.zeros(max(MAX_PHASES, p.n_phases), np.float32)  # (a size LLVM cannot fold)
    pw = borrowed(pw_own)
    acc = borrowed(acc_own)
    rel, slack = _pulse_sum_slack(m, sp, pw.size // MAX_PHASES)
    # The binade of s - 1 the slicer's chip table was made for ([chip_lo, chip_top)), and
    # the starts of it the table fits ([chip_lo, chip_hi)); none yet.
    chip_lo = chip_top = chip_hi = 0
    pulse_k = 4.0 * (0.5 * sp) * p.pulse_to_noise  # the pulse sum's threshold per noise mean
    while s < last:
        on_tail = (s < busy_end) | ((soft_lo <= s) & (s < soft_hi))
        if not on_tail:
            # Skip to the next hit, but not into the soft tail if it lies ahead (busy_end
            # and the soft tail change only at a candidate, so nothing else turns on_tail).
            lim = last if soft_lo <= s else min(last, int(math.ceil(soft_lo)))
            s = start + _next_hit(s1, s - start, lim - start)
            if s >= lim:
                continue
        elif not _stage1(s1, s - start, on_tail):
            s += 1
            continue
        stats[3] += 1
        nl = noise[s // NOISE_BLOCK]
        if (not on_tail and rel >= 0.0 and s + PULSE_SUM_J0 >= 0
                and _stage1_pulses(m, s, off) < PULSE_SUM_GATE * nl
                and not _pulse_sum_passes(m, s, pw, acc,
                                          pulse_k * nl - rel * abs(pulse_k * nl) - slack)):
            s += 1
            continue
        if (not on_tail and p.coarse > 0.0
                and not _coarse_phases(c, m, s, sp, nl, p, pt.edge_at, pt.edge_frac)):
            s += 1
            continue
        if s - 1 >= CHIP_TABLE_FROM and not chip_lo <= s - 1 < chip_top:
            chip_lo, chip_top, chip_hi = _chip_table(sp, pt.offset, p.n_phases, s - 1,
                                                     pt.chip_at, pt.chip_frac)
        tab = chip_lo <= s - 1 < chip_hi
        if not _score_phases(c, m, s, sp, nl, busy_end, soft_lo, soft_hi, p, pt, tab):
            s += 1
            continue
        stats[0] += 1
        _rank_phases(pt, p.n_phases, on_tail and p.rank_data)
        best_score, best_fix, best_t0, f_nb, f_t0, f_lev = _try_phases(
            c, m, s, sp, nl, on_tail, t0_s, rate_hz, p, tabs, ic, pt, w, best, tab)
        if best_score < S_CLEAN11 and sp == 2.0:
            best_score, best_fix, best_t0 = _try_sample_starts(
                m, s, nl, busy_end, on_tail, t0_s, rate_hz, p, tabs, ic, pt, w, back, seq,
                memo, stats[1], best, best_score, best_fix, best_t0)
        if best_score == S_NONE:
            # (Hits inside that frame's data, where its pulses pass for a preamble, do not
            # displace it.)
            if f_nb > 0 and not on_tail and f_t0 > soft_hi and f_lev > p.repair_snr * nl:
                soft_hi = f_t0 + (PREAMBLE_US + f_nb) * sp
                soft_lo = soft_hi - PREAMBLE_US * sp - 1.0
            # The phases tried span 3 samples: on a frame's tail, where nearly every sample
            # is a hit, the next-but-one start still overlaps them.
            s += 2 if (on_tail or p.step2) else 1
            continue
        nbits = 112 if (best[0] >> 3) >= 16 else 56
        nout, last_score = _recover_chain(c, m, best_t0, sp, nl, t0_s, rate_hz, p, tabs, ic,
                                          out, stats, nout, last_idx, last_end, last_score,
                                          prev_end)
        if best_score >= S_CLEAN11:
            _learn_icao(ic, best, t0_s + best_t0 / rate_hz)
        end = best_t0 + (PREAMBLE_US + nbits) * sp
        if nout < maxout:
            _put(out, nout, best, best_t0, best_fix,
                 _power_db(m, int(best_t0 + PREAMBLE_US * sp), int(end)))
            last_idx = nout
            last_score = best_score
            prev_end = last_end
            last_end = end
            nout += 1
        stats[1] += 1
        if best_fix > 0:
            stats[2] += 1
        busy_end = end
        s = max(s + 1, int(_tail_scan_from(m, best_t0, nbits, sp, nl)))
    carry[0] = last_end
    carry[1] = last_score
    keep(pt_own, w_own, best_own, back_own, seq_own, memo_own, s1_own, pw_own, acc_own)
    return nout, s


SYNC_LEVEL = 3.0  # a sync-word candidate's first data chip pair over this many noise means


@njit(cache=True, error_model="numpy")
def _chip_edges(d0: float, chip: float, at: np.ndarray, frac: np.ndarray) -> None:
    """Edge k of the data chips of a frame starting at whole sample p lies at
    p + at[k] + frac[k] (at whole, 0 <= frac < 1): d0 + k chip from p, so the same split
    for every start (made once per call, not a float-to-int conversion and back at each
    edge read; the fraction is that of d0 + k chip, not of p + d0 + k chip: the same
    within a rounding of the latter, ~1e-10 sample)."""
    for k in range(at.size):
        _split_edge(d0 + k * chip, at, frac, k)


@njit(cache=True, error_model="numpy", inline="always")
def _chip_pair(c: np.ndarray, m: np.ndarray, p: int, at: np.ndarray, frac: np.ndarray,
               j: int) -> tuple[float, float]:
    # Bit j's first and second chip integrals of the frame at whole sample p >= 0 (its
    # edges 2j, 2j + 1, 2j + 2 from _chip_edges; read unsigned, as in _cum).
    e0 = _edge_at(c, m, p, at, frac, 2 * j)
    e1 = _edge_at(c, m, p, at, frac, 2 * j + 1)
    e2 = _edge_at(c, m, p, at, frac, 2 * j + 2)
    return e1 - e0, e2 - e1


@njit(cache=True, error_model="numpy", inline="always")
def _sync_df(c: np.ndarray, m: np.ndarray, p: int, at: np.ndarray, frac: np.ndarray,
             chip: float, nl: float) -> int:
    # The DF of a frame starting at whole sample p (its data chips' edges at, frac) if it
    # is 11, 17 or 18 and its first 5 bits are lit (their pulses average SYNC_LEVEL noise
    # means); else 0. A start is given up at the first bit that fits none of 01011, 10001,
    # 10010 (nearly every start). Inlined: called for every start the gate passes, a call
    # copied its five arrays' descriptors (some 30 words) onto the stack each time.
    df = 0
    hi = 0.0
    for j in range(5):
        f1, f2 = _chip_pair(c, m, p, at, frac, j)
        df = (df << 1) | (1 if f1 > f2 else 0)
        hi += max(f1, f2)
        if ((j == 1 and (df == 0 or df == 3)) or (j == 2 and df != 2 and df != 4)
                or (j == 3 and df != 5 and df != 8 and df != 9)):
            return 0
    if (df != 11 and df != 17 and df != 18) or hi < 5 * SYNC_LEVEL * nl * chip:
        return 0
    return df


@njit(cache=True, error_model="numpy")
def _slice_chips(c: np.ndarray, m: np.ndarray, p: int, at: np.ndarray, frac: np.ndarray,
                 j0: int, j1: int, msg: np.ndarray) -> None:
    # Bits j0..j1-1 of the frame starting at whole sample p (_sync_df), first chip against
    # second, ORed into msg.
    for j in range(j0, j1):
        f1, f2 = _chip_pair(c, m, p, at, frac, j)
        if f1 > f2:
            msg[j >> 3] |= np.uint8(0x80 >> (j & 7))


@njit(cache=True, error_model="numpy")
def _gate_block(m: np.ndarray, c: np.ndarray, p0: int, n: int, oa: int, ob: int, thr: float,
                at: np.ndarray, frac: np.ndarray, gate: np.ndarray, k0: int) -> None:
    # The header-search gate of starts p0 .. p0+n-1 (one noise block: one threshold) into
    # gate[k0:k0+n]: bit 0's chips (samples p + oa and p + ob) hold a pulse, and the first
    # five bits, sliced as _sync_df slices them (the same edges, the same arithmetic), are a
    # DF 11, 17 or 18 (01011, 10001, 10010), which some 29 starts in 32 fail. No branch and
    # unsigned indices, so the loop is vectorised; the eleven edges are read as _edge_at
    # reads them but from locals (through _chip_pair the loop is not vectorised: the header
    # search took 4.8 ms a copy of modes1.bin's 2.4 Msps copy instead of 2.7).
    base = np.uint64(p0)
    ua = np.uint64(oa)
    ub = np.uint64(ob)
    kb = np.uint64(k0)
    a0, a1, a2, a3 = np.uint64(at[0]), np.uint64(at[1]), np.uint64(at[2]), np.uint64(at[3])
    a4, a5, a6, a7 = np.uint64(at[4]), np.uint64(at[5]), np.uint64(at[6]), np.uint64(at[7])
    a8, a9, a10 = np.uint64(at[8]), np.uint64(at[9]), np.uint64(at[10])
    f0, f1, f2, f3, f4, f5, f6 = frac[0], frac[1], frac[2], frac[3], frac[4], frac[5], frac[6]
    f7, f8, f9, f10 = frac[7], frac[8], frac[9], frac[10]
    for j in range(n):
        i = base + np.uint64(j)
        lit = not max(m[i + ua], m[i + ub]) < thr
        e0 = c[i + a0] + f0 * m[i + a0]
        e1 = c[i + a1] + f1 * m[i + a1]
        e2 = c[i + a2] + f2 * m[i + a2]
        e3 = c[i + a3] + f3 * m[i + a3]
        e4 = c[i + a4] + f4 * m[i + a4]
        e5 = c[i + a5] + f5 * m[i + a5]
        e6 = c[i + a6] + f6 * m[i + a6]
        e7 = c[i + a7] + f7 * m[i + a7]
        e8 = c[i + a8] + f8 * m[i + a8]
        e9 = c[i + a9] + f9 * m[i + a9]
        e10 = c[i + a10] + f10 * m[i + a10]
        bit0 = e1 - e0 > e2 - e1
        bit1 = e3 - e2 > e4 - e3
        bit2 = e5 - e4 > e6 - e5
        bit3 = e7 - e6 > e8 - e7
        bit4 = e9 - e8 > e10 - e9
        df = (bit0 << 4) | (bit1 << 3) | (bit2 << 2) | (bit3 << 1) | bit4
        gate[kb + np.uint64(j)] = lit & ((df == 11) | (df == 17) | (df == 18))


@njit(cache=True, error_model="numpy")
def _gate_codes(m: np.ndarray, c: np.ndarray, start: int, lim: int, oa: int, ob: int,
                noise: np.ndarray, at: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """The gate of every start in [start, lim) at once (gate[p - start]), the threshold
    SYNC_LEVEL noise means of the block of sample p + oa; at, frac: the data chips'
    edges (_chip_edges)."""
    gate = np.zeros(max(lim - start, 0), np.bool_)
    p = start
    last_b = noise.size - 1
    while p < lim:
        b = (p + oa) // NOISE_BLOCK
        e = lim if b >= last_b else min(lim, (b + 1) * NOISE_BLOCK - oa)
        _gate_block(m, c, p, e - p, oa, ob, SYNC_LEVEL * noise[min(b, last_b)], at, frac,
                    gate, p - start)
        p = e
    return gate


@njit(_INT(_F32, _F64, _INT, _INT, _FLT, _F32, _FLT, _FLT, _U32, _I64, _F64, _FLT, _F64, _F64,
           _U8_2, _F64, _F64, _INT), cache=True, nogil=True, error_model="numpy")
def sync_search(m, c, start, stop, sp, noise, t0_s, rate_hz, crc_table, keys, times, ttl,
                busy_lo, busy_hi, out_msg, out_pos, out_rssi, nout0):
    """Find DF11/17/18 frames by their header (DF + a recently heard ICAO) where the
    preamble was not detected (damaged, e.g. a spliced capture); return the new count.

    Only frames whose CRC is clean (DF11: any interrogator code) from an address in the
    recent-ICAO table are kept: 5 DF bits + 24 address bits + the parity make the false
    rate negligible. c is the running sum of m (the one demodulate read). busy_lo/busy_hi
    (sorted) are the spans of frames already accepted:
    a start inside one is skipped. Starts are tried on whole samples in [start, stop).
    """
    n = m.size
    m = borrowed(m)  # (no reference counting: see demodulate)
    c = borrowed(c)
    noise = borrowed(noise)
    crc_table = borrowed(crc_table)
    busy_lo = borrowed(busy_lo)
    busy_hi = borrowed(busy_hi)
    out_msg = borrowed(out_msg)
    out_pos = borrowed(out_pos)
    out_rssi = borrowed(out_rssi)
    ic = borrowed(IcaoTable(keys, times, ttl))
    chip = 0.5 * sp
    d0 = PREAMBLE_US * sp
    maxout = out_msg.shape[0]
    nout = nout0
    msg_own = np.zeros(14, np.uint8)
    msg = borrowed(msg_own)
    # The first byte of every address in the table: a start whose address (bits 8-31)
    # begins with another byte cannot be known, and bits 8-15 tell it (nearly every start
    # that gets that far).
    top_own = np.zeros(256, np.bool_)
    top = borrowed(top_own)
    for k in range(keys.size):
        if keys[k] >= 0:
            top[(keys[k] >> 16) & 0xFF] = True
    nb = busy_lo.size
    ib = 0
    p = max(start, 0)  # (>= 0 from the Decoder; the chip edges are read unsigned)
    lim = min(stop, n - int((PREAMBLE_US + 112) * sp) - 2)
    at_own = np.zeros(2 * 112 + 1, np.int64)  # the data chips' edges from a start
    frac_own = np.zeros(2 * 112 + 1, np.float64)
    _chip_edges(d0, chip, at_own, frac_own)
    at = borrowed(at_own)
    frac = borrowed(frac_own)
    # The gate of all starts at once (_gate_codes) when int(p + d0) = p + int(d0) for
    # every start p, and so for bit 0's second chip: when the fractions are clear of the
    # rounding of p + d0 (under 1e-6 for p < 2^31). Otherwise start by start below only.
    oa = int(d0)
    ob = int(d0 + chip)
    fa = d0 - oa
    fb = (d0 + chip) - ob
    fast = (0 <= start and lim < (1 << 31) and (fa == 0.0 or 1e-6 < fa < 1.0 - 1e-6)
            and ((fa == 0.0 and fb == 0.0) or 1e-6 < fb < 1.0 - 1e-6))
    gate_own = (_gate_codes(m, c, start, lim, oa, ob, noise, at, frac) if fast
                else np.zeros(0, np.bool_))
    gate = borrowed(gate_own)
    while p < lim:
        if fast and not gate[np.uint64(p - start)]:  # most starts: a quick skip (p >= start)
            p += 1
            continue
        while ib < nb and busy_hi[ib] <= p:
            ib += 1
        if ib < nb and busy_lo[ib] <= p:
            p = max(p + 1, int(math.ceil(busy_hi[ib])))
            continue
        a = p + d0
        ia = int(a)
        nl = noise[min(ia // NOISE_BLOCK, noise.size - 1)]
        # Cheap gate: bit 0 has a pulse in one of its chips.
        if max(m[ia], m[min(int(a + chip), n - 1)]) < SYNC_LEVEL * nl:
            p += 1
            continue
        df = _sync_df(c, m, p, at, frac, chip, nl)
        if df == 0:
            p += 1
            continue
        # The address next: its first byte, then the rest of the first 32 bits.
        for k in range(14):
            msg[k] = 0
        _slice_chips(c, m, p, at, frac, 8, 16, msg)
        if not top[msg[1]]:
            p += 1
            continue
        _slice_chips(c, m, p, at, frac, 0, 8, msg)
        _slice_chips(c, m, p, at, frac, 16, 32, msg)
        if (df == 18 and (msg[0] & 7) != 0  # DF18 CF != 0 carries no ICAO address
                or not _icao_known(ic, _icao_of(msg), t0_s + p / rate_hz)):
            p += 1
            continue
        nbits = 112 if df >= 16 else 56
        _slice_chips(c, m, p, at, frac, 32, nbits, msg)
        syn = _crc_syndrome(msg, nbits // 8, crc_table)
        if not (syn == 0 or (df == 11 and (syn & 0xFFFF80) == 0)):
            p += 1
            continue
        if nout < maxout:
            out_msg[nout, :] = msg
            out_pos[nout] = float(p)
            out_rssi[nout] = _power_db(m, int(a), int(a + nbits * sp))
            nout += 1
        p = int(a + nbits * sp) - int(PREAMBLE_US * sp)
    keep(msg_own, top_own, gate_own, at_own, frac_own)
    return nout
