"""Explicit 8-wide vector operations for the hot loops (LLVM vectors through a Numba intrinsic).

LLVM does not vectorise the WENO stencils' accumulation by itself: each stencil member adds its
5 x 8 outer product (test functions x [basis, data differences]) into sums that stay in memory
because Numba's arrays may alias. :func:`axpy8` does one row of it, ``acc[ia:ia+8] += p *
r[ir:ir+8]``, as one vector multiply and one vector add of 8 doubles (an AVX-512 register; two
AVX2 registers elsewhere: LLVM legalises the vector type for any target).

Each element gets exactly the operations of the scalar ``acc[k] += p * r[k]`` (a rounded
product, then a rounded sum; no fused multiply-add), so results are bit-identical to the scalar
loop: the tests compare them.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

LANES = 8


@intrinsic
def axpy8(typingctx, acc, ia, r, ir_, p):
    """acc[ia:ia+8] += p * r[ir:ir+8] (C-contiguous float64 arrays of any dimension, indexed
    flat: offsets in elements from the first; no bounds check). Taking the arrays whole, not a
    row view, keeps the hot loops free of the view objects' reference counting."""
    ok = all(
        isinstance(a, types.Array) and a.layout == "C" and a.dtype == types.float64
        for a in (acc, r)
    )
    if not ok:
        return None
    sig = types.void(acc, types.intp, r, types.intp, types.float64)

    def codegen(context, builder, signature, args):
        acc_v, ia_v, r_v, ir_v, p_v = args
        acc_arr = context.make_array(signature.args[0])(context, builder, acc_v)
        r_arr = context.make_array(signature.args[2])(context, builder, r_v)
        vty = ir.VectorType(ir.DoubleType(), LANES)
        pa = builder.bitcast(builder.gep(acc_arr.data, [ia_v]), vty.as_pointer())
        pr = builder.bitcast(builder.gep(r_arr.data, [ir_v]), vty.as_pointer())
        va = builder.load(pa, align=8)
        vr = builder.load(pr, align=8)
        undef = ir.Constant(vty, ir.Undefined)
        splat = builder.insert_element(undef, p_v, ir.Constant(ir.IntType(32), 0))
        mask = ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES)
        splat = builder.shuffle_vector(splat, undef, mask)
        builder.store(builder.fadd(va, builder.fmul(splat, vr)), pa, align=8)
        return context.get_dummy_value()

    return sig, codegen
