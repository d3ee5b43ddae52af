"""numpy's PCG64 stream, compiled: the raw 64-bit words of ``Generator.bit_generator.random_raw``.

PCG64 (O'Neill's XSL-RR 128/64, numpy's default bit generator) steps a 128-bit LCG, ``s <- s M +
inc`` mod 2^128, and returns ``rotr64(hi(s) ^ lo(s), hi(s) >> 58)`` of each new state. numpy
calls the step through a function pointer, one word at a time, on one dependency chain. Here
four chains run side by side, each stepping four states at once (``s <- s M^4 + inc (1 + M + M^2
+ M^3)``), in the 128-bit integer arithmetic of LLVM: the same words, about 1.7x faster. The
generator's state is read and written through its ``state`` property, so it ends where
``random_raw`` leaves it (its buffered 32-bit half word untouched).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645  # PCG's default 128-bit multiplier
_WORD = (1 << 64) - 1
_MOD = 1 << 128
_CHAINS = 4
_INCREMENT_4 = sum(pow(MULTIPLIER, j, _MOD) for j in range(_CHAINS)) % _MOD  # x inc


def _halves(value: int) -> tuple[np.uint64, np.uint64]:
    return np.uint64(value >> 64), np.uint64(value & _WORD)


_M, _M4 = _halves(MULTIPLIER), _halves(pow(MULTIPLIER, _CHAINS, _MOD))


@intrinsic
def _muladd(typingctx, a_hi, a_lo, m_hi, m_lo, c_hi, c_lo):  # pragma: no cover - compiled
    """(a m + c) mod 2^128 of 128-bit numbers given as (hi, lo) uint64 halves."""
    u64 = types.uint64
    sig = types.UniTuple(u64, 2)(u64, u64, u64, u64, u64, u64)

    def codegen(context, builder, signature, args):
        i128, i64, shift = ir.IntType(128), ir.IntType(64), ir.Constant(ir.IntType(128), 64)

        def joined(hi, lo):
            return builder.or_(builder.shl(builder.zext(hi, i128), shift), builder.zext(lo, i128))

        r = builder.add(builder.mul(joined(args[0], args[1]), joined(args[2], args[3])),
                        joined(args[4], args[5]))
        halves = (builder.trunc(builder.lshr(r, shift), i64), builder.trunc(r, i64))
        return context.make_tuple(builder, signature.return_type, halves)

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _output(hi, lo):  # pragma: no cover - compiled
    x, rot = hi ^ lo, hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, nogil=True)
def _words(s_hi, s_lo, inc_hi, inc_lo, m, m4, c4, out):  # pragma: no cover - compiled
    """Fill ``out`` with the stream after state s; returns the last state (hi, lo).
    m, m4, c4: (hi, lo) of M, M^4 and inc (1 + M + M^2 + M^3)."""
    n = out.shape[0]
    h0, l0 = _muladd(s_hi, s_lo, m[0], m[1], inc_hi, inc_lo)
    h1, l1 = _muladd(h0, l0, m[0], m[1], inc_hi, inc_lo)
    h2, l2 = _muladd(h1, l1, m[0], m[1], inc_hi, inc_lo)
    h3, l3 = _muladd(h2, l2, m[0], m[1], inc_hi, inc_lo)
    last = (s_hi, s_lo)
    full = n - n % 4
    for e in range(0, full, 4):
        out[e], out[e + 1] = _output(h0, l0), _output(h1, l1)
        out[e + 2], out[e + 3] = _output(h2, l2), _output(h3, l3)
        last = (h3, l3)
        h0, l0 = _muladd(h0, l0, m4[0], m4[1], c4[0], c4[1])
        h1, l1 = _muladd(h1, l1, m4[0], m4[1], c4[0], c4[1])
        h2, l2 = _muladd(h2, l2, m4[0], m4[1], c4[0], c4[1])
        h3, l3 = _muladd(h3, l3, m4[0], m4[1], c4[0], c4[1])
    if n > full:
        out[full], last = _output(h0, l0), (h0, l0)
    if n > full + 1:
        out[full + 1], last = _output(h1, l1), (h1, l1)
    if n > full + 2:
        out[full + 2], last = _output(h2, l2), (h2, l2)
    return last


def random_raw(rng: np.random.Generator, n: int) -> np.ndarray:
    """``rng.bit_generator.random_raw(n)`` (n uint64 words), the generator advanced the same;
    compiled for PCG64, numpy's own call for any other bit generator."""
    bit_generator = rng.bit_generator
    if type(bit_generator) is not np.random.PCG64:
        return bit_generator.random_raw(n)
    state = bit_generator.state
    s, inc = state["state"]["state"], state["state"]["inc"]
    out = np.empty(n, np.uint64)
    hi, lo = _words(*_halves(s), *_halves(inc), _M, _M4, _halves(inc * _INCREMENT_4 % _MOD), out)
    state["state"]["state"] = (int(hi) << 64) | int(lo)
    bit_generator.state = state
    return out
