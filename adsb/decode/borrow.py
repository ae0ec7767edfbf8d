"""Borrowed views of arrays inside a compiled kernel: no reference counting on them.

numba counts references to every array it copies into a variable: an inlined stage's
parameters, a named tuple's fields read out, a slice. Each count is an atomic operation
(NRT_incref/NRT_decref, a `lock xadd` on the array's MemInfo), and in a kernel of several
thousand basic blocks LLVM's reference-count pruning leaves most of them: on a dense
capture they took ~20 % of the demodulator's compiled time, run per stage-1 hit and per
phase sliced, on arrays that live for the whole call anyway.

`borrowed(x)` is x (an array, or a tuple or named tuple of arrays) with no MemInfo: the same
data, shape and strides, so every count on it is a null test and a return. The view owns
nothing: it must not outlive x's owner, be returned, or be stored where it could. A kernel
borrows its arguments (the caller's arrays outlive the call) and its scratch arrays, whose
owners it keeps to the end with `keep(owner)` (numba frees a variable after its last use).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array

_TUPLES = (types.UniTuple, types.Tuple, types.NamedUniTuple, types.NamedTuple)


def _borrow_value(context: Any, builder: Any, ty: types.Type, val: Any) -> Any:
    # The value of type ty with every array in it stripped of its MemInfo and parent.
    if isinstance(ty, types.Array):
        src = make_array(ty)(context, builder, value=val)
        dst = make_array(ty)(context, builder, value=src._getvalue())
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        return dst._getvalue()
    if not isinstance(ty, _TUPLES):
        return val  # a scalar (no MemInfo)
    out = val
    for k, member in enumerate(ty.types):
        out = builder.insert_value(
            out, _borrow_value(context, builder, member, builder.extract_value(val, k)), k)
    return out


def _borrowable(ty: types.Type) -> bool:
    if isinstance(ty, types.Array):
        return True
    if isinstance(ty, _TUPLES):
        return all(_borrowable(t) or isinstance(t, (types.Number, types.Boolean))
                   for t in ty.types)
    return False


def _borrowed(typingctx: Any, x: types.Type) -> Any:
    if not _borrowable(x):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return _borrow_value(context, builder, sig.args[0], args[0])

    return x(x), codegen


_T = TypeVar("_T")
# x with no reference counting (see the module docstring); compiled code only.
borrowed = cast(Callable[[_T], _T], intrinsic(_borrowed))


@njit(cache=True)
def keep(*owners: Any) -> None:
    """A last use of owners: numba frees none of them before this point."""
    return None
