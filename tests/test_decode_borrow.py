"""adsb.decode.borrow: borrowed views share their owner's data and count no references."""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np
from numba import njit

from adsb.decode.borrow import borrowed, keep


class Pair(NamedTuple):
    a: np.ndarray
    b: np.ndarray
    k: float


@njit
def _sum(x, n):
    s = 0.0
    for i in range(n):
        s += x[i]
    return s


@njit(inline="always")
def _stage(t, n):
    # A stage inlined into a loop, taking a named tuple of arrays and passing one on:
    # numba counts a reference to each array it copies into the stage's variables, and
    # LLVM's pruning leaves those counts in place.
    s = 0.0
    for i in range(n):
        if t.a[i] < 0.0:
            return -1.0
        t.b[i] = t.a[i] * 2.0
    if n > 2:
        s += _sum(t.b, n)
    return s


@njit
def _with_borrow(a, b, n):
    t = borrowed(Pair(a, b, 1.0))
    s = 0.0
    for k in range(n):
        s += _stage(t, k)
    return s


@njit
def _without_borrow(a, b, n):
    t = Pair(a, b, 1.0)
    s = 0.0
    for k in range(n):
        s += _stage(t, k)
    return s


def _nrt_refs(dispatcher) -> int:
    asm = next(iter(dispatcher.inspect_asm().values()))
    body = asm.split("_ZN7cpython")[0]  # the compiled function, not its Python wrapper
    return len(re.findall(r"NRT_(?:incref|decref)", body))


def test_borrowed_views_count_no_references_where_plain_arrays_do():
    a = np.arange(8, dtype=np.float64)
    b = np.zeros(8)
    a2, b2 = a.copy(), b.copy()
    assert _with_borrow(a, b, 6) == _without_borrow(a2, b2, 6)
    np.testing.assert_array_equal(a, a2)  # the views wrote through to the same data
    np.testing.assert_array_equal(b, b2)
    assert _nrt_refs(_without_borrow) > 0  # numba counts the inlined stage's references
    assert _nrt_refs(_with_borrow) == 0


@njit
def _tuple_and_scratch(a, b):
    t = borrowed(Pair(a, b, 3.0))
    own = np.zeros(4)
    x = borrowed(own)
    for i in range(4):
        x[i] = t.a[i] + t.k
        t.b[i] = x[i]
    total = x.sum()
    keep(own)
    return total


def test_borrowed_named_tuple_and_kept_scratch_array():
    a = np.arange(4, dtype=np.float64)
    b = np.zeros(4)
    assert _tuple_and_scratch(a, b) == 18.0
    np.testing.assert_array_equal(b, a + 3.0)
