"""Explicit 8-wide vector operations for the hot loops (LLVM vectors through a Numba intrinsic).

LLVM does not vectorise the WENO stencils' accumulation by itself: each stencil member adds its
5 x 8 outer product (test functions x [basis, data differences]) to a stencil chosen by the
member's sector, and the sums are a reduction in a fixed order. :func:`sum_outer` sums one
stencil's 5 x 8 system over its member list with the five rows held in vector registers of 8
doubles for the whole loop (an AVX-512 register; two AVX2 registers elsewhere: LLVM legalises
the vector type for any target). Its predecessor, ``axpy8`` (one row ``acc[ia:ia+8] += p *
r[ir:ir+8]`` a call), kept the sums in memory, so each member's update waited on the store of
the one before: 6.6 against 2.9 ns a member and stencil (docs/performance.md).

Each element gets exactly the operations of the scalar ``acc[k] += p * r[k]`` (a rounded
product, then a rounded sum; no fused multiply-add), so results are bit-identical to the scalar
loop: the tests compare them.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 8


@intrinsic
def sum_outer(typingctx, acc, ia, T, D, lst, l0, n):
    """acc[ia + 8k + l] = sum over c < n of P_k R_l (k < 5, l < 8), members in list order.

    Member c is m = lst[l0 + c]; its test-function values are P_k = T[k, m] (k < 5) and its
    eight-vector R = [T[5, m] .. T[9, m], D[4, m], D[5, m], D[6, m]] (basis values, then data
    differences): the structure-of-arrays member table of the WENO fast path. The five rows of
    the sum are vector registers that start at +0.0 and get, member after member, a rounded
    product and then a rounded sum: the operations and the order of ``acc[k] = 0; acc[k] += p *
    r``, so the result is bit-identical to the scalar loop. ``acc`` (flat), ``T`` and ``D`` (2-D)
    C-contiguous float64, ``lst`` int64; no bounds check.
    """
    ok = (
        isinstance(acc, types.Array)
        and acc.layout == "C"
        and acc.dtype == types.float64
        and all(
            isinstance(a, types.Array)
            and a.layout == "C"
            and a.ndim == 2
            and a.dtype == types.float64
            for a in (T, D)
        )
        and isinstance(lst, types.Array)
        and lst.dtype == types.int64
    )
    if not ok:
        return None
    sig = types.void(acc, types.intp, T, D, lst, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        acc_v, ia_v, t_v, d_v, lst_v, l0_v, n_v = args
        acc_arr = context.make_array(signature.args[0])(context, builder, acc_v)
        t_arr = context.make_array(signature.args[2])(context, builder, t_v)
        d_arr = context.make_array(signature.args[3])(context, builder, d_v)
        lst_arr = context.make_array(signature.args[4])(context, builder, lst_v)
        t_row = cgutils.unpack_tuple(builder, t_arr.shape, 2)[1]
        d_row = cgutils.unpack_tuple(builder, d_arr.shape, 2)[1]
        vty = ir.VectorType(ir.DoubleType(), LANES)
        ity = ir.IntType(64)
        i32 = ir.IntType(32)
        undef = ir.Constant(vty, ir.Undefined)
        mask = ir.Constant(ir.VectorType(i32, LANES), [0] * LANES)
        rows = [
            cgutils.alloca_once_value(builder, ir.Constant(vty, [0.0] * LANES)) for _ in range(5)
        ]

        def at(arr, row_len, k, m):
            off = builder.add(builder.mul(ir.Constant(ity, k), row_len), m)
            return builder.load(builder.gep(arr.data, [off]))

        with cgutils.for_range(builder, n_v) as loop:
            m = builder.load(builder.gep(lst_arr.data, [builder.add(l0_v, loop.index)]))
            r = undef
            for l in range(5):
                r = builder.insert_element(r, at(t_arr, t_row, 5 + l, m), ir.Constant(i32, l))
            for l in range(3):
                r = builder.insert_element(r, at(d_arr, d_row, 4 + l, m), ir.Constant(i32, 5 + l))
            for k in range(5):
                p = at(t_arr, t_row, k, m)
                splat = builder.shuffle_vector(
                    builder.insert_element(undef, p, ir.Constant(i32, 0)), undef, mask
                )
                a = builder.load(rows[k])
                builder.store(builder.fadd(a, builder.fmul(splat, r)), rows[k])
        for k in range(5):
            pa = builder.gep(acc_arr.data, [builder.add(ia_v, ir.Constant(ity, 8 * k))])
            builder.store(builder.load(rows[k]), builder.bitcast(pa, vty.as_pointer()), align=8)
        return context.get_dummy_value()

    return sig, codegen
