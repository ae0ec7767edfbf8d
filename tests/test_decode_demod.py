"""Demodulator, repair and streaming pipeline on the real capture and on synthetic I/Q."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from datafiles import MODES1
from hypothesis import given, settings
from hypothesis import strategies as st

from adsb.crc import parity, syndrome
from adsb.decode import repair
from adsb.decode.pipeline import Decoder, DecodeStats, check_rate, decode_iq
from adsb.encode.ppm import modulate_frame, to_bytes
from adsb.iq_formats import BYTES_PER_SAMPLE, FORMATS
from adsb.synth import df11, frame_mix, scene, score


def _frame17(rng: np.random.Generator, icao: int = 0x4840D6) -> bytes:
    payload = bytes([0x8D]) + icao.to_bytes(3, "big") + rng.integers(0, 256, 7, np.uint8).tobytes()
    payload = bytes([payload[0], *payload[1:4], 0x58, *payload[5:]])  # TC 11: a position
    return payload + parity(payload).to_bytes(3, "big")


def _ap_frame(df: int, icao: int, body: bytes) -> bytes:
    """An address/parity frame (DF4/5/20/21): AP = CRC XOR address."""
    payload = bytes([(df << 3) | (body[0] & 7)]) + body[1:]
    return payload + (parity(payload) ^ icao).to_bytes(3, "big")


def _burst_stream(frames: list[bytes], rate_hz: float, rng: np.random.Generator,
                  amp: float = 0.5, noise: float = 0.01) -> tuple[np.ndarray, list[float]]:
    sp = rate_hz / 1e6
    parts, starts, t = [], [], 0
    for data in frames:
        gap = int(rng.uniform(30, 80) * sp)
        frac = float(rng.uniform(0, 1))
        parts.append(np.zeros(gap, np.complex64))
        t += gap
        starts.append(t + frac)
        b = modulate_frame(data, rate_hz, frac_offset=frac, amplitude=amp,
                           phase_rad=float(rng.uniform(0, 6.28)))
        parts.append(b)
        t += b.size
    parts.append(np.zeros(int(200 * sp), np.complex64))
    iq = np.concatenate(parts)
    iq += (rng.normal(0, noise, (iq.size, 2)) @ [1, 1j]).astype(np.complex64)
    return iq, starts


def _decode(raw: bytes, rate_hz: float, fmt: str = "cu8", **kw: Any) -> list:
    return list(decode_iq([raw], rate_hz, fmt, **kw))


def test_modes1_capture_accepts_frames_and_all_pass_crc() -> None:
    st = DecodeStats()
    data = MODES1.read_bytes()
    chunk = 100_001  # odd on purpose: samples split across chunks
    frames = list(decode_iq((data[i:i + chunk] for i in range(0, len(data), chunk)), 2e6,
                            "cu8", stats=st))
    assert len(frames) >= 345  # antirez dump1090 accepts 284 at 2.0 Msps, readsb 345 at 2.4
    assert st.synced > 0  # some of them only by the header of the known aircraft
    assert st.accepted == len(frames) and st.samples == len(data) // 2
    for f in frames:
        df = f.data[0] >> 3
        if df in (17, 18):
            assert syndrome(f.data) == 0
        elif df == 11:
            assert syndrome(f.data) & 0xFFFF80 == 0
        else:  # address/parity: the address must be the aircraft heard in DF11/17
            assert syndrome(f.data) == 0x4D2023
        assert -40.0 < f.rssi_dbfs < 0.0
    ts = [f.timestamp_12mhz for f in frames]
    assert ts == sorted(ts) and len(set(ts)) == len(ts)
    # Chunking does not change the result.
    assert [f.data for f in frames] == [f.data for f in _decode(data, 2e6)]


@pytest.mark.parametrize("rate_hz", [2.0e6, 2.4e6, 3.2e6, 6.0e6])
def test_clean_frames_at_any_rate_long_and_short(rate_hz: float) -> None:
    rng = np.random.default_rng(int(rate_hz))
    sent = [_frame17(rng) if i % 3 else df11(0x4840D6 + i) for i in range(60)]
    iq, starts = _burst_stream(sent, rate_hz, rng)
    frames = _decode(to_bytes(iq, "cu8"), rate_hz)
    by_data = dict(zip(sent, starts, strict=True))
    assert all(f.data in by_data for f in frames)  # nothing invented
    # At 2.0 Msps a band-limited pulse is one sample wide and a rare bit pattern is
    # sliced wrong even without noise (59 of 60 here); from 2.4 Msps on, all decode.
    assert len(frames) >= (58 if rate_hz < 2.4e6 else 60)
    for f in frames:
        s = by_data[f.data]
        # t_s is the preamble start; the 12 MHz clock is at the end of bit 56, as Beast.
        assert abs(f.t_s * rate_hz - s) < 1.0
        expect = (s / rate_hz + 64e-6) * 12e6
        assert abs(f.timestamp_12mhz - expect) <= 12e6 / rate_hz
        assert f.corrected_bits == 0 or rate_hz < 2.4e6


@pytest.mark.parametrize("fmt", FORMATS)
def test_formats_give_the_same_frames(fmt: str) -> None:
    rng = np.random.default_rng(7)
    sent = [_frame17(rng) for _ in range(20)]
    iq, _ = _burst_stream(sent, 2.4e6, rng)
    assert [f.data for f in _decode(to_bytes(iq, fmt), 2.4e6, fmt)] == sent


def test_frames_across_chunk_boundaries_are_kept() -> None:
    rng = np.random.default_rng(3)
    sent = [_frame17(rng) for _ in range(40)]
    iq, _ = _burst_stream(sent, 2.4e6, rng)
    raw = to_bytes(iq, "cu8")
    for chunk in (777, 4096, 65_537):
        dec = Decoder(2.4e6, "cu8")
        got = []
        for i in range(0, len(raw), chunk):
            got += dec.feed(raw[i:i + chunk])
        got += dec.flush()
        assert [f.data for f in got] == sent, chunk


def _flip(data: bytes, *bits: int) -> bytes:
    return repair.flip_bits(data, bits)


def test_one_bit_repair_and_two_bit_only_when_asked() -> None:
    rng = np.random.default_rng(11)
    good = [_frame17(rng) for _ in range(4)]
    one = _flip(good[1], 60)
    two = _flip(good[2], 50, 90)
    iq, _ = _burst_stream([good[0], one, two, good[3]], 2.4e6, rng)
    raw = to_bytes(iq, "cu8")
    st = DecodeStats()
    got = _decode(raw, 2.4e6, stats=st)
    assert [f.data for f in got] == [good[0], good[1], good[3]]
    assert [f.corrected_bits for f in got] == [0, 1, 0] and st.repaired == 1
    got2 = _decode(raw, 2.4e6, fix_bits=2)
    assert [f.data for f in got2] == good
    assert [f.corrected_bits for f in got2] == [0, 1, 2, 0]
    assert [f.data for f in _decode(raw, 2.4e6, fix_bits=0)] == [good[0], good[3]]


def test_repair_never_changes_df_and_address_only_into_known() -> None:
    rng = np.random.default_rng(12)
    a = _frame17(rng, icao=0xABCDEF)
    df_hit = _flip(a, 2)  # DF 17 -> 21: must not be "repaired" back or across
    aa_unknown = _flip(_frame17(rng, icao=0x123456), 20)
    aa_known = _flip(_frame17(rng, icao=0xABCDEF), 20)
    iq, _ = _burst_stream([df_hit, aa_unknown, a, aa_known], 2.4e6, rng)
    got = _decode(to_bytes(iq, "cu8"), 2.4e6)
    assert [f.data for f in got] == [a, _flip(aa_known, 20)]
    assert got[1].corrected_bits == 1


def test_icao_filter_for_address_parity_frames() -> None:
    rng = np.random.default_rng(13)
    icao = 0x3C6586
    df4 = _ap_frame(4, icao, bytes([0x20, 0x00, 0x19, 0x18]))
    df20 = _ap_frame(20, icao, bytes([0xA0, 0x00, 0x19, 0x18]) + bytes(range(7)))
    hello = _frame17(rng, icao=icao)
    iq, _ = _burst_stream([df4, hello, df20, df4], 2.4e6, rng)
    got = _decode(to_bytes(iq, "cu8"), 2.4e6)
    # The first DF4 comes before the address is known and is dropped, as dump1090 does.
    assert [f.data for f in got] == [hello, df20, df4]


def test_check_frame_policy_matches_the_kernel() -> None:
    filt = repair.IcaoFilter()
    rng = np.random.default_rng(14)
    a = _frame17(rng, icao=0x4CA1B2)
    assert repair.check_frame(_flip(a, 20), filt, 0.0) is None  # address unknown yet
    assert repair.check_frame(a, filt, 0.0) == (a, 0)
    assert repair.check_frame(_flip(a, 20), filt, 1.0) == (a, 1)
    assert repair.check_frame(_flip(a, 1), filt, 1.0) is None
    assert repair.check_frame(_flip(a, 40, 70), filt, 1.0) is None
    assert repair.check_frame(_flip(a, 40, 70), filt, 1.0, max_bits=2) == (a, 2)
    assert not filt.known(0x4CA1B2, 1000.0)  # expired after the TTL
    assert len(repair.TABLE1_112.syndromes) == 107 and len(repair.TABLE1_56.syndromes) == 44


def test_noise_only_gives_no_frames() -> None:
    rng = np.random.default_rng(15)
    n = 2_400_000 * 2
    iq = (rng.normal(0, 0.025 / np.sqrt(2), (n, 2)) @ [1, 1j]).astype(np.complex64)
    st = DecodeStats()
    assert _decode(to_bytes(iq, "cu8"), 2.4e6, stats=st) == []
    assert st.samples == n and st.accepted == 0


def test_synthetic_mix_decodes_well_at_moderate_snr() -> None:
    rng = np.random.default_rng(16)
    iq, sent = scene(rng, 2.4e6, frame_mix(rng, 300), (14.0, 30.0), overlap_share=0.0)
    frames = _decode(to_bytes(iq, "cu8"), 2.4e6)
    found, false, _ = score(sent, [(f.data, f.t_s * 2.4e6) for f in frames], 2.4e6)
    assert found.mean() > 0.97 and false == 0


def test_odd_byte_count_is_counted_and_the_rest_decoded() -> None:
    rng = np.random.default_rng(17)
    sent = [_frame17(rng) for _ in range(5)]
    iq, _ = _burst_stream(sent, 2.4e6, rng)
    st = DecodeStats()
    got = _decode(to_bytes(iq, "cu8") + b"\x80", 2.4e6, stats=st)
    assert [f.data for f in got] == sent and st.dropped_bytes == 1


@pytest.mark.parametrize("rate", [None, 1e6, 1.99e6, 1e9, float("nan")])
def test_bad_rates_name_the_field(rate: float | None) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        check_rate(rate)
    with pytest.raises(ValueError, match="rate_hz"):
        Decoder(rate, "cu8")  # type: ignore[arg-type]  # a wrong type on purpose


def test_bad_format_names_the_field() -> None:
    with pytest.raises(ValueError, match="format"):
        Decoder(2e6, "cu16")


def test_overlapping_pair_both_decoded() -> None:
    # B's preamble starts 3 us before A ends and is 6 dB stronger: A's last bits are
    # garbled by B's pulses (read from their clean chips), B's preamble sits on A's tail.
    # Both come out, in order.
    rng = np.random.default_rng(19)
    rate = 2.4e6
    sp = rate / 1e6
    a, b = _frame17(rng, icao=0x40621D), _frame17(rng, icao=0x40621E)
    ba = modulate_frame(a, rate, frac_offset=0.3, amplitude=0.3, phase_rad=0.4)
    bb = modulate_frame(b, rate, frac_offset=0.7, amplitude=0.6, phase_rad=2.1)
    start_b = int(100 * sp + 117 * sp)
    iq = np.zeros(int(600 * sp), np.complex64)
    iq[int(100 * sp):int(100 * sp) + ba.size] += ba
    iq[start_b:start_b + bb.size] += bb
    iq += (rng.normal(0, 0.01, (iq.size, 2)) @ [1, 1j]).astype(np.complex64)
    raw = to_bytes(iq, "cu8")
    got = _decode(raw, rate)
    assert [f.data for f in got] == [a, b]
    assert got[1].corrected_bits == 0


@settings(max_examples=40, deadline=None)
@given(data=st.binary(min_size=0, max_size=30_000), cuts=st.lists(st.integers(0, 30_000),
                                                                   max_size=6),
       fmt=st.sampled_from(FORMATS))
def test_any_bytes_in_any_chunks_never_crash(data: bytes, cuts: list[int], fmt: str) -> None:
    bps = BYTES_PER_SAMPLE[fmt]
    if fmt == "cf32":  # keep the floats finite: random bytes can spell NaN or inf
        n = len(data) // 4
        data = np.frombuffer(data[:4 * n], np.uint8).astype("<f4").tobytes() + data[4 * n:]
    edges = sorted({0, len(data), *[c for c in cuts if c <= len(data)]})
    dec = Decoder(2.4e6, fmt)
    frames = []
    for a, b in zip(edges, edges[1:], strict=False):
        frames += dec.feed(data[a:b])
    frames += dec.flush()
    assert dec.stats.samples == len(data) // bps
    assert dec.stats.dropped_bytes == len(data) % bps
    for f in frames:  # whatever comes out passed the checks
        assert syndrome(f.data) == 0 or (f.data[0] >> 3) not in (17, 18)


def test_soft_repair_flips_only_uncertain_bits_into_a_known_aircraft() -> None:
    from adsb.crc import CRC_TABLE as crc_table
    from adsb.decode import demod

    assert demod.DemodParams().soft_bits == 0  # off by default
    rng = np.random.default_rng(20)
    good = _frame17(rng, icao=0x71BC01)
    bad = _flip(good, 60, 90)  # two errors: beyond the 1-bit table
    bits = np.unpackbits(np.frombuffer(bad, np.uint8)).astype(np.float64)
    lo, hi = bits.copy(), 1.0 - bits  # full-margin chips ...
    for j in (60, 90, 33, 101):  # ... but four uncertain ones, two of them wrong
        lo[j], hi[j] = 0.5 + 0.05 * (bits[j] - 0.5), 0.5 - 0.05 * (bits[j] - 0.5)
    filt = repair.IcaoFilter()
    msg = np.frombuffer(bad, np.uint8).copy()
    out = np.zeros(14, np.uint8)
    t1, t5 = repair.TABLE1_112, repair.TABLE1_56
    tabs = demod.CrcTables(t1.syndromes, t1.positions, t5.syndromes, t5.positions,
                           t1.syndromes, t1.positions, False, crc_table, repair.EBIT_112,
                           repair.EBIT_56)
    icao = demod.IcaoTable(filt.keys, filt.times, 60.0)
    args = (msg, lo, hi, 112, 3, out, tabs, icao, 1.0)
    sc, n = demod._soft_repair(*args)
    assert sc == demod.S_NONE  # address never heard
    filt.add(0x71BC01, 0.5)
    sc, n = demod._soft_repair(*args)
    assert sc == demod.S_SOFT and n == 2 and out.tobytes() == good
    lo[90], hi[90] = bits[90], 1.0 - bits[90]  # a wrong bit sliced with full margin
    sc, n = demod._soft_repair(*args)
    assert sc == demod.S_NONE


@pytest.mark.parametrize("fmt", ["cs8", "cf32"])
def test_digital_silence_gives_few_candidates_and_frames_after_it_decode(fmt: str) -> None:
    # A dongle dropout or a zero-padded file: the noise floor must not fall to 0, or every
    # sample becomes a preamble candidate (~100x slower than noise; it stalled a Pi).
    rng = np.random.default_rng(31)
    rate = 2.4e6
    n = int(2 * rate)
    zeros = bytes(n * {"cs8": 2, "cf32": 8}[fmt])
    st0 = DecodeStats()
    assert list(decode_iq([zeros[i:i + (1 << 20)] for i in range(0, len(zeros), 1 << 20)],
                          rate, fmt, stats=st0)) == []
    noisy = (rng.normal(0, 0.025 / np.sqrt(2), (n // 4, 2)) @ [1, 1j]).astype(np.complex64)
    st1 = DecodeStats()
    assert _decode(to_bytes(noisy, fmt), rate, fmt, stats=st1) == []
    assert st0.samples == n
    # Silence is quieter than noise: it may not cost more stage-2 work than a quarter as
    # many noisy samples (the candidate count is what made it slow; it is deterministic).
    assert st0.candidates <= st1.candidates and st0.candidates < 100
    # Faint clean frames on silence (no noise at all) still decode.
    sent = [_frame17(rng, icao=0x3C0000 + k) for k in range(5)]
    iq, _ = _burst_stream(sent, rate, rng, amp=0.05, noise=0.0)
    pad = np.zeros(50_000, np.complex64)
    got = _decode(to_bytes(np.concatenate((pad, iq, pad)), fmt), rate, fmt)
    assert [f.data for f in got] == sent


def test_2msps_frames_on_sample_instants_decode_once_each() -> None:
    # At exactly 2 Msps a frame that starts on a sample instant shows every pulse as two
    # half-level samples, and first-chip-vs-second-chip slicing is a coin toss: such frames
    # were missed, or came out as a DF11 with a false IID next to nothing. Every frame must
    # come out exactly once, at its start, however the stream is cut.
    rng = np.random.default_rng(33)
    rate = 2e6
    sent = frame_mix(rng, 300)
    parts, starts, t = [], [], 0
    for k, data in enumerate(sent):
        gap = int(rng.uniform(30, 80) * 2)
        frac = (0.0, 0.02, 0.98, float(rng.uniform(0, 1)))[k % 4]
        parts.append(np.zeros(gap, np.complex64))
        t += gap
        starts.append(t + frac)
        b = modulate_frame(data, rate, frac_offset=frac, amplitude=0.5,
                           phase_rad=float(rng.uniform(0, 6.28)))
        parts.append(b)
        t += b.size
    parts.append(np.zeros(400, np.complex64))
    iq = np.concatenate(parts)
    iq += (rng.normal(0, 0.01, (iq.size, 2)) @ [1, 1j]).astype(np.complex64)
    raw = to_bytes(iq, "cu8")
    chunk = 7_777 * 2
    got = list(decode_iq((raw[i:i + chunk] for i in range(0, len(raw), chunk)), rate, "cu8"))
    assert [f.data for f in got] == sent
    for f, s0 in zip(got, starts, strict=True):
        assert abs(f.t_s * rate - s0) < 1.0


def test_2msps_filtered_frames_near_sample_instants_decode() -> None:
    # Band-limited pulses at 2 Msps whose edges fall near the sample instants spread over
    # three samples; the sequence fit (demod._slice_mlse) must recover them at high SNR
    # (the phase slicer alone lost ~7 % of them at 20-30 dB), with no false frames.
    rng = np.random.default_rng(35)
    rate = 2e6
    iq, sent = scene(rng, rate, frame_mix(rng, 400), (20.0, 30.0), overlap_share=0.0)
    got = [(f.data, f.t_s * rate) for f in _decode(to_bytes(iq, "cu8"), rate)]
    found, false, _ = score(sent, got, rate)
    frac = np.array([s.start % 1.0 for s in sent])
    edge = (frac < 0.1) | (frac > 0.9)
    assert edge.sum() > 40 and found[edge].all()
    assert found.mean() > 0.995 and false == 0


def test_no_frame_is_emitted_twice_with_overlaps_and_small_chunks() -> None:
    # Each decoded frame must be a distinct transmission (same bytes, start within 3 us),
    # with overlapping pairs and chunks far shorter than a frame (boundaries everywhere).
    rng = np.random.default_rng(37)
    rate = 2e6
    iq, sent = scene(rng, rate, frame_mix(rng, 600), (12.0, 40.0), overlap_share=0.1,
                     noise_rms=0.01)
    raw = to_bytes(iq, "cu8")
    step = 4_098
    got = list(decode_iq((raw[i:i + step] for i in range(0, len(raw), step)), rate, "cu8"))
    used: set[int] = set()
    for f in got:
        # A DF11 whose parity error reads as an interrogator code is that same reply.
        match = [i for i, s in enumerate(sent)
                 if (s.data == f.data or (f.data[0] >> 3 == 11 and s.data[:4] == f.data[:4]))
                 and abs(s.start - f.t_s * rate) < 6 and i not in used]
        assert match, f"{f.data.hex()} at {f.t_s * rate:.1f} matches no unused sent frame"
        used.add(match[0])
    assert len(used) > 0.9 * len(sent)


@pytest.mark.parametrize("rate_hz", [2.0e6, 2.4e6])
def test_frame_with_damaged_preamble_found_by_header_only_from_known_address(
        rate_hz: float) -> None:
    rng = np.random.default_rng(31)
    sp = rate_hz / 1e6
    known, unknown = 0x4D2023, 0x3C6586
    first, damaged, stranger = _frame17(rng, known), _frame17(rng, known), _frame17(rng, unknown)
    parts = [np.zeros(int(100 * sp), np.complex64)]
    for i, data in enumerate((first, damaged, stranger)):
        # Mid-sample timing: header slicing is plain chip against chip (no sequence fit).
        b = modulate_frame(data, rate_hz, frac_offset=0.5, amplitude=0.5)
        if i:  # a splice took the preamble: only the data block is left
            b[: int(7.5 * sp)] = 0
        parts += [b, np.zeros(int(60 * sp), np.complex64)]
    iq = np.concatenate(parts)
    iq += (rng.normal(0, 0.01, (iq.size, 2)) @ [1, 1j]).astype(np.complex64)
    raw = to_bytes(iq, "cu8")
    st = DecodeStats()
    got = [f.data for f in decode_iq([raw], rate_hz, "cu8", stats=st)]
    assert got == [first, damaged] and st.synced == 1  # never the unheard address
    assert [f.data for f in decode_iq([raw], rate_hz, "cu8", sync=False)] == [first]


def _overlap_chain(rng: np.random.Generator, rate: float, frames: list[bytes],
                   amps: list[float], overlaps_us: list[float]) -> tuple[bytes, list[float]]:
    """cu8 bytes of frames each starting overlaps_us[k] before the previous one ends."""
    sp = rate / 1e6
    t = 100.0 * sp
    starts = []
    for k in range(len(frames)):
        if k:
            t = starts[-1] + (8 + 8 * len(frames[k - 1])) * sp - overlaps_us[k - 1] * sp
        starts.append(t + float(rng.uniform(0, 1)))
    iq = np.zeros(int(starts[-1] + 200 * sp), np.complex64)
    for s0, data, amp in zip(starts, frames, amps, strict=True):
        i0 = int(s0)
        b = modulate_frame(data, rate, frac_offset=s0 - i0, amplitude=amp,
                           phase_rad=float(rng.uniform(0, 6.28)))
        iq[i0:i0 + b.size] += b
    iq += (rng.normal(0, 0.025 / np.sqrt(2), (iq.size, 2)) @ [1, 1j]).astype(np.complex64)
    return to_bytes(iq, "cu8"), starts


@pytest.mark.parametrize("seed", [41, 42, 43])
def test_chain_of_three_overlapping_frames_all_decoded(seed: int) -> None:
    # A faint DF11 ends under B's preamble, B ends under the strongest C's: the scan reads
    # only C; B is found under C's preamble, then A under B's, with the IID of A clean (its
    # last bits are under B's pulses: read plainly they give a false interrogator code).
    # The three were heard before (clean frames first): a recovery that flips bits must
    # come from a known address.
    rng = np.random.default_rng(seed)
    rate = 2.4e6
    a, b, c = df11(0x3C6586), _frame17(rng, icao=0x4CA7E1), _frame17(rng, icao=0xA1B2C3)
    heard, _ = _overlap_chain(rng, rate, [a, b, c], [0.3, 0.3, 0.3], [-40.0, -40.0])
    raw, starts = _overlap_chain(rng, rate, [a, b, c], [0.14, 0.3, 0.7], [5.5, 6.5])
    got = _decode(heard + raw, rate)
    assert [f.data for f in got] == [a, b, c] * 2
    for f, s0 in zip(got[3:], starts, strict=True):
        assert abs(f.t_s * rate - len(heard) / 2 - s0) < 1.5


def test_overlapping_pairs_decode_both_at_2_4_msps() -> None:
    # 150 pairs, the later starting 0-8 us before the earlier ends, 13-30 dB each, in
    # random order of strength: nearly all frames of both kinds, no false frame.
    rng = np.random.default_rng(44)
    rate = 2.4e6
    pool = frame_mix(rng, 300)
    sent, raws = [], []
    for k in range(150):
        amps = [0.025 * 10 ** (rng.uniform(13, 30) / 20) for _ in range(2)]
        raw, starts = _overlap_chain(rng, rate, pool[2 * k:2 * k + 2], amps,
                                     [float(rng.uniform(0, 8))])
        raws.append(raw)
        sent.append(pool[2 * k:2 * k + 2])
    st = DecodeStats()
    got = list(decode_iq(raws, rate, "cu8", stats=st))
    want = [d for pair in sent for d in pair]
    hits = sum(1 for d in want if d in {f.data for f in got})
    assert hits >= 0.97 * len(want)
    assert {f.data for f in got} <= set(want)


def test_coarse_phase_test_loses_no_frame() -> None:
    # The quarter-phase pre-test is a speed-up only: near the threshold it must decode
    # what testing all 32 phases decodes.
    from adsb.decode.demod import DemodParams

    rng = np.random.default_rng(45)
    iq, sent = scene(rng, 2.4e6, frame_mix(rng, 900), (9.0, 13.0))
    raw = to_bytes(iq, "cu8")
    found = {}
    for name, coarse in (("full", 0.0), ("fast", DemodParams().coarse)):
        got = _decode(raw, 2.4e6, params=DemodParams(coarse=coarse))
        found[name], false, _ = score(sent, [(f.data, f.t_s * 2.4e6) for f in got], 2.4e6)
        assert false == 0
    assert DemodParams().coarse > 0 and found["full"].sum() > 400
    assert (found["full"] & ~found["fast"]).sum() <= 2


def test_stage1_weakest_pulse_test_stops_hits_in_data_and_loses_no_frame() -> None:
    # Stage 1's weakest-pulse test stops most hits inside other frames' data (modes1.bin,
    # a dense real capture), and the frames are those without it (near the threshold too).
    from adsb.decode.demod import DemodParams

    data = MODES1.read_bytes()
    rng = np.random.default_rng(47)
    iq, _ = scene(rng, 2.4e6, frame_mix(rng, 900), (9.0, 13.0))
    for raw, rate in ((data, 2.0e6), (to_bytes(iq, "cu8"), 2.4e6)):
        frames = {}
        hits = {}
        for w in (0.0, DemodParams().stage1_weakest):
            st = DecodeStats()
            got = list(decode_iq([raw], rate, "cu8", stats=st,
                                 params=DemodParams(stage1_weakest=w)))
            frames[w] = sorted((f.data, round(f.t_s * rate)) for f in got)
            hits[w] = st.candidates
        off, on = frames.values()
        assert len(on) == len(off) and [d for d, _ in on] == [d for d, _ in off]
        assert all(abs(a - b) <= 1 for (_, a), (_, b) in zip(on, off, strict=True))
        if rate == 2.0e6:
            assert len(on) >= 382
            assert hits[DemodParams().stage1_weakest] < 0.75 * hits[0.0]


def test_feeding_after_flush_goes_on_with_the_sample_clock() -> None:
    # A source that flushes at a pause and then resumes: the frames after the pause keep
    # their true stream times.
    rng = np.random.default_rng(46)
    rate = 2.4e6
    sent = [_frame17(rng, icao=0x400000 + k) for k in range(6)]
    iq1, s1 = _burst_stream(sent[:3], rate, rng)
    iq2, s2 = _burst_stream(sent[3:], rate, rng)
    dec = Decoder(rate, "cu8")
    got = dec.feed(to_bytes(iq1, "cu8")) + dec.flush()
    got += dec.feed(to_bytes(iq2, "cu8")) + dec.flush()
    assert [f.data for f in got] == sent
    want = s1 + [iq1.size + x for x in s2]
    for f, x in zip(got, want, strict=True):
        assert abs(f.t_s * rate - x) < 1.5


def test_passing_phases_are_ranked_as_by_the_full_sort() -> None:
    # _rank_passing sorts only the phases that passed the preamble test; they must come
    # out in the order the full (stable) sort of all phases gives them, ties included.
    from adsb.decode.demod import _rank, _rank_passing

    rng = np.random.default_rng(47)
    for n in (1, 7, 32):
        for _ in range(200):
            corr = rng.integers(0, 6, n).astype(np.float64)  # many ties
            okph = rng.random(n) < rng.random()
            full = np.empty(n, np.int64)
            part = np.empty(n, np.int64)
            _rank(corr, full, n)
            _rank_passing(corr, okph, part, n)
            k = int(okph.sum())
            assert list(part[:k]) == [ph for ph in full if okph[ph]]
            assert sorted(part) == list(range(n))


def test_phases_on_a_tail_alternate_by_preamble_and_by_data() -> None:
    # On a decoded frame's tail the order alternates the best by preamble correlation and
    # the best by data contrast, each phase once.
    from adsb.decode.demod import _phases, _rank_phases

    rng = np.random.default_rng(48)
    pt = _phases()
    n = pt.corr.size
    for _ in range(200):
        pt.corr[:] = rng.integers(0, 8, n)
        pt.dcorr[:] = rng.integers(0, 8, n)
        _rank_phases(pt, n, True)
        by_corr = sorted(range(n), key=lambda ph: -pt.corr[ph])  # stable, as _rank
        by_data = sorted(range(n), key=lambda ph: -pt.dcorr[ph])
        want: list[int] = []
        for pair in zip(by_corr, by_data, strict=True):
            for ph in pair:
                if ph not in want:
                    want.append(ph)
        assert list(pt.order) == want


def test_noise_percentile_near_the_last_is_np_partitions() -> None:
    # noise_floor's bracketed selection (_kth_near) gives np.partition's k-th value when
    # it lies in the bracket around the guess, and says so (-1) otherwise; ties and NaN.
    from adsb.decode.demod import NOISE_BRACKET, _kth_near

    rng = np.random.default_rng(49)
    buf = np.empty(300, np.float32)
    found = 0
    for trial in range(400):
        x = np.abs(rng.normal(0, 0.1, 256)).astype(np.float32)
        if trial % 3 == 1:
            x = np.round(x * 64) / np.float32(64)  # many ties
        if trial % 5 == 2:
            x[rng.integers(0, 256, 20)] = np.nan
        k = int(rng.integers(0, 256))
        want = np.partition(x, k)[k]
        guess = np.float32(want * rng.uniform(0.8, 1.2)) if trial % 7 else np.float32(0)
        got = _kth_near(x[::1], k, guess, buf)
        inside = guess > 0 and NOISE_BRACKET[0] * guess <= want <= NOISE_BRACKET[1] * guess
        if got >= 0:
            found += 1
            assert got == want
        else:
            assert not inside or np.isnan(want)
    assert found > 200


@pytest.mark.parametrize(("rate_hz", "n_phases"), [(2.0e6, 32), (2.4e6, 32), (2.4e6, 7),
                                                   (8.0e6, 32)])
def test_pulse_sum_bound_rejects_only_what_the_preamble_test_rejects(
        rate_hz: float, n_phases: int) -> None:
    # The scan skips a stage-1 hit when no phase's pulse sum can pass (_pulse_sum_passes):
    # it must never skip one at which a phase's mean pulse passes the preamble test, on
    # noise and on the real capture, and it must skip most noise hits (else it is no gain).
    from adsb.decode import demod
    from adsb.decode.iq import magnitude

    rng = np.random.default_rng(50)
    p = demod.DemodParams(n_phases=n_phases).kernel()
    sp = rate_hz / 1e6
    noise_iq = (rng.normal(0, 0.05, (int(0.1 * rate_hz), 2)) @ [1, 1j]).astype(np.complex64)
    inputs = [magnitude(to_bytes(noise_iq, "cu8"), "cu8")]
    if rate_hz == 2.0e6:
        inputs.append(magnitude(MODES1.read_bytes()[:400_000], "cu8"))
    for m in inputs:
        noise = demod.noise_floor(m, demod.NOISE_BLOCK, demod.NOISE_SPAN)
        c = demod.RunningSum().of(m)
        last = m.size - int(130 * sp)
        codes = demod._stage1_codes(m, 2, last, demod._stage1_offsets(sp), noise, p)
        w = demod._pulse_weights(sp, n_phases)
        acc = np.zeros(demod.MAX_PHASES, np.float32)
        rel, slack = demod._pulse_sum_slack(m, sp, w.size // demod.MAX_PHASES)
        assert rel >= 0.0
        hits = passing = skipped = 0
        for s in np.flatnonzero(codes & demod.S1_PULSES)[:3000] + 2:
            nl = float(noise[s // demod.NOISE_BLOCK])
            lim = 2.0 * sp * p.pulse_to_noise * nl
            bound = demod._pulse_sum_passes(m, int(s), w, acc, lim - rel * lim - slack)
            exact = any(demod._preamble(c, m, demod._phase_t0(int(s), ph, n_phases), sp)[1]
                        > p.pulse_to_noise * nl for ph in range(n_phases))
            hits += 1
            passing += exact
            skipped += not bound
            assert bound or not exact, f"sample {s}"
        assert hits > 500 and (passing > 0 or sp > 3.0)  # (8 Msps noise: few pass at all)
        if m is inputs[0]:
            assert skipped > 0.8 * (hits - passing)


def test_magnitude_compiled_lookup_is_numpys() -> None:
    # The compiled table lookup (bytes: read-only; bytearray: writable) gives numpy's
    # fancy-indexed lookup; an unaligned buffer takes numpy's path.
    from adsb.decode import iq

    rng = np.random.default_rng(51)
    raw = rng.integers(0, 256, 20_002, np.uint8).tobytes()
    for fmt in ("cu8", "cs8"):
        want = iq._LUT[fmt][np.frombuffer(raw[:20_000], "<u2")]
        for src in (raw[:20_000], bytearray(raw[:20_000]), memoryview(raw)[1:20_001]):
            got = iq.magnitude(src, fmt)
            ref = want if not isinstance(src, memoryview) else \
                iq._LUT[fmt][np.frombuffer(src, "<u2")]
            assert got.dtype == np.float32 and np.array_equal(got, ref)


@pytest.mark.parametrize("rate_hz", [2.0e6, 2.4e6, 8.0e6])
def test_the_chip_table_holds_the_slicers_edges_bit_for_bit(rate_hz: float) -> None:
    # The slicer reads its edges from a table made once per binade of the hit's start
    # (demod._chip_table): each must be the float the additions it replaces give, from
    # any start of the range the table says it holds.
    from adsb.decode import demod

    sp = rate_hz / 1e6
    half = 0.5 * sp
    offset = np.zeros(demod.MAX_PHASES)
    demod._phase_offsets(32, offset)
    at = np.zeros(demod.MAX_PHASES * demod.TABLE_EDGES, np.int64)
    frac = np.zeros(demod.MAX_PHASES * demod.TABLE_EDGES)
    rng = np.random.default_rng(7)

    def split(x: float) -> tuple[int, float]:
        return int(x), x - int(x)  # as demod._cum splits an edge

    for b0 in (demod.CHIP_TABLE_FROM, 5_000, 131_089, 262_100):
        lo, top, hi = demod._chip_table(sp, offset, 32, b0, at, frac)
        assert lo <= b0 < top == 2 * lo
        assert lo < hi < top - (demod.PREAMBLE_US + 112) * sp
        for b in [lo, hi - 1, *rng.integers(lo, hi, 20)]:
            for ph in (0, 5, 31):
                j = ph * demod.TABLE_EDGES
                a = (float(b) + offset[ph]) + demod.PREAMBLE_US * sp  # _try_phases's start
                a0 = a
                want = [split(a)]
                for _ in range(112):
                    want += [split(a + half), split(a + sp)]
                    a += sp
                for bit in range(demod.RANK_BITS):  # the ranking's edges (_data_chips)
                    x = a0 + bit * sp
                    want += [split(x), split(x + half), split(x + sp)]
                got = [(int(b + at[j + k]), float(frac[j + k]))
                       for k in range(demod.TABLE_EDGES)]
                assert got == want, (b, ph)
