"""Explicit 8-wide vector operations for the hot loops (LLVM vectors through a Numba intrinsic).

LLVM does not vectorise the WENO stencils' accumulation by itself: each stencil member adds its
5 x 8 outer product (test functions x [basis, data differences]) to a stencil chosen by the
member's sector, and the sums are a reduction in a fixed order. :func:`sum_outer` sums one
stencil's 5 x 8 system over its member list with the five rows held in vector registers of 8
doubles for the whole loop (one AVX-512 register in a function marked by :func:`wide_vectors`,
two 256-bit halves otherwise; LLVM legalises the vector type for any target). Keeping the sums
in registers matters: with the rows in memory, each member's update waits on the store of the
one before (docs/performance.md).

Each element gets exactly the operations of the scalar ``acc[k] += p * r[k]`` (a rounded
product, then a rounded sum; no fused multiply-add), so results are bit-identical to the scalar
loop: the tests compare them.

The other intrinsics here replace loops whose data-dependent stores or branches LLVM cannot
vectorise, each with the scalar loop's results entry for entry (tested): :func:`bucket8` sorts
members into lists by vector compress, :func:`gather_row8` gathers a neighbour row by whole-row
vector loads and an 8 x 8 transpose, :func:`fill_cell` fills the neighbour search's rows eight
candidates at a time by compress and masked stores, and :func:`solve_gj5x8` solves eight 5 x 5
systems, one a vector lane. ``llvm.experimental.vector.compress`` needs LLVM 19 or later
(llvmlite 0.45 brings LLVM 20; pyproject.toml asks for it). Where an instruction these rely on
is AVX-512's (the compress, fast masked stores), the code takes another form on CPUs without it
(``HAS_AVX512`` false, e.g. AMD's Zen 3; docs/performance.md); the results are the same bits on
every CPU. A change to this file recompiles every kernel that inlines these intrinsics: the
engine's cache stamp covers all of its files (:mod:`engine._jitcache`).
"""

from __future__ import annotations

from llvmlite import binding as _llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 8

#: whether this host's CPU has AVX-512 (LLVM's view of it, which is what the kernels are
#: compiled for; Numba's cache keys its entries by the CPU and its features)
_FEATURES = _llvm.get_host_cpu_features()
HAS_AVX512 = bool(_FEATURES.get("avx512f", False))
HAS_AVX2 = bool(_FEATURES.get("avx2", False))

#: the LLVM function attribute :func:`wide_vectors` sets
WIDE_ATTRIBUTE = '"prefer-vector-width"="512"'


@intrinsic
def wide_vectors(typingctx):
    """Let LLVM use 512-bit vector registers in the function this is called from.

    LLVM tunes the AVX-512 Intel cores it knows (Skylake-SP onwards, Rocket Lake among them) to
    prefer 256-bit vectors ("prefer-256-bit"): the loop vectoriser then makes 4-wide double
    loops, and the backend splits the 8-wide vectors of :func:`sum_outer` and
    :func:`solve_gj5x8` into two halves. The function attribute ``prefer-vector-width=512``
    lifts that for one function. It pays in the WENO fast path
    (:func:`engine.numerics.weno._weno_rows_fast`) and in the standard SPH pass, not in the
    RSPH pair block (docs/performance.md), so only those call this. Every lane does the same
    operations whatever the width, so results are bit-identical (tested); on a CPU without
    AVX-512 the attribute changes nothing. Call it as a statement; in a ``prange`` body it
    marks the outlined loop function, elsewhere the enclosing compiled function (the inlined
    helpers included). If a future llvmlite refuses the attribute, it is left out (speed
    only).
    """
    sig = types.void()

    def codegen(context, builder, signature, args):
        try:
            # llvmlite's FunctionAttributes accepts only its list of known attribute names; a
            # string attribute goes into the set (the attributes print in sorted order)
            set.add(builder.function.attributes, WIDE_ATTRIBUTE)
        except (AttributeError, TypeError):
            pass
        return context.get_dummy_value()

    return sig, codegen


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


def _splat(builder, v, vt):
    """The scalar v in every lane of the vector type vt."""
    i32 = ir.IntType(32)
    u = ir.Constant(vt, ir.Undefined)
    zeros = ir.Constant(ir.VectorType(i32, vt.count), [0] * vt.count)
    return builder.shuffle_vector(builder.insert_element(u, v, ir.Constant(i32, 0)), u, zeros)


def _vname(vt):
    """LLVM's type suffix of a vector type: v8f64, v8i64, v8i32."""
    e = vt.element
    return f"v{vt.count}" + ("f64" if isinstance(e, ir.DoubleType) else f"i{e.width}")


def _llvm_call(builder, name, ret, args):
    """A call of the LLVM intrinsic ``name`` (declared in the module once)."""
    fn = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ret, [a.type for a in args]), name
    )
    return builder.call(fn, args)


def _masked_load(builder, ptr, mask, passthru, align):
    """Lanes of the vector at ptr where mask is set, passthru's elsewhere (no access there)."""
    vt = passthru.type
    args = [
        builder.bitcast(ptr, vt.as_pointer()),
        ir.Constant(ir.IntType(32), align),
        mask,
        passthru,
    ]
    return _llvm_call(builder, f"llvm.masked.load.{_vname(vt)}.p0", vt, args)


def _masked_store(builder, v, ptr, mask, align):
    """The lanes of v where mask is set, stored to the vector at ptr (no access elsewhere)."""
    args = [v, builder.bitcast(ptr, v.type.as_pointer()), ir.Constant(ir.IntType(32), align), mask]
    _llvm_call(builder, f"llvm.masked.store.{_vname(v.type)}.p0", ir.VoidType(), args)


def _compress(builder, v, mask, passthru):
    """The lanes of v where mask is set, in order, packed into the first lanes."""
    name = f"llvm.experimental.vector.compress.{_vname(v.type)}"
    return _llvm_call(builder, name, v.type, [v, mask, passthru])


def _perm_table(module, name, nbits, lanes_of):
    """A constant global of 2**nbits <8 x i32> permutations (for ``vpermd``), entry k
    ``lanes_of(selected)`` for the bit positions set in k, in order; made once a module."""
    if name in module.globals:
        return module.globals[name]
    vt = ir.VectorType(ir.IntType(32), 8)
    ty = ir.ArrayType(vt, 1 << nbits)
    entries = []
    for k in range(1 << nbits):
        lanes = lanes_of([j for j in range(nbits) if k >> j & 1])
        entries.append(ir.Constant(vt, lanes + [0] * (8 - len(lanes))))
    gv = ir.GlobalVariable(module, ty, name)
    gv.linkage = "internal"
    gv.global_constant = True
    gv.initializer = ir.Constant(ty, entries)
    return gv


def _pack4_table(module):
    """The permutations of :func:`_pack_halves`: entry k (a 4-bit mask) moves the selected
    64-bit lanes of a 4-lane vector, as pairs of 32-bit lanes, to the front in order."""

    def lanes(sel):  # the unselected 64-bit lanes take lane 0, as pairs of 32-bit lanes too
        return [x for j in sel + [0] * (4 - len(sel)) for x in (2 * j, 2 * j + 1)]

    return _perm_table(module, "wenosph.simd.pack4", 4, lanes)


def _pack_halves(builder, ids, mask, dst, c):
    """AVX2's stand-in for an 8-lane compress store: each 4-lane half of the i64 vector ``ids``
    packed to the front by a permutation from a 16-entry table (``vpermd``, one instruction)
    and stored whole at ``dst`` (the first half) and after the first half's selected lanes
    (the second); returns c advanced by the selected lanes. LLVM expands
    ``llvm.experimental.vector.compress`` without AVX-512 into a store and a select a lane
    (bucket8 2.15 microseconds a WENO particle on an AMD EPYC, 0.57-0.63 with this). x86 with
    AVX2 only: elsewhere the callers take the scalar loop (weno.VECTOR_BUCKET)."""
    ity = ir.IntType(64)
    i32 = ir.IntType(32)
    v8i32 = ir.VectorType(i32, 8)
    v4i64 = ir.VectorType(ity, 4)
    table = _pack4_table(builder.module)
    bits = builder.zext(builder.bitcast(mask, ir.IntType(8)), i32)
    out = dst
    for half in range(2):
        part = builder.shuffle_vector(
            ids, ids, ir.Constant(ir.VectorType(i32, 4), [4 * half + j for j in range(4)])
        )
        k = builder.and_(builder.lshr(bits, ir.Constant(i32, 4 * half)), ir.Constant(i32, 15))
        perm = builder.load(builder.gep(table, [ir.Constant(i32, 0), k]), align=32)
        packed = _llvm_call(
            builder, "llvm.x86.avx2.permd", v8i32, [builder.bitcast(part, v8i32), perm]
        )
        builder.store(
            builder.bitcast(packed, v4i64), builder.bitcast(out, v4i64.as_pointer()), align=8
        )
        if half == 0:  # the second half goes after the first's selected lanes
            out = builder.gep(
                dst, [builder.zext(_llvm_call(builder, "llvm.ctpop.i32", i32, [k]), ity)]
            )
    return builder.add(c, builder.zext(_llvm_call(builder, "llvm.ctpop.i32", i32, [bits]), ity))


def _pack8_table(module):
    """The permutations of :func:`_pack8`: entry k (an 8-bit mask) moves the selected 32-bit
    lanes of an 8-lane vector to the front in order (8 KB)."""
    return _perm_table(module, "wenosph.simd.pack8", 8, list)


def _pack8(builder, v, mask):
    """AVX2's stand-in for ``llvm.experimental.vector.compress`` of an 8 x i32 vector (the
    selected lanes first, in order; the other lanes' values unspecified): one ``vpermd`` by a
    permutation from a 256-entry table. x86 with AVX2 only."""
    i32 = ir.IntType(32)
    v8i32 = ir.VectorType(i32, 8)
    table = _pack8_table(builder.module)
    k = builder.zext(builder.bitcast(mask, ir.IntType(8)), i32)
    perm = builder.load(builder.gep(table, [ir.Constant(i32, 0), k]), align=32)
    return _llvm_call(builder, "llvm.x86.avx2.permd", v8i32, [v, perm])


def _popcount8(builder, mask):
    """The number of set lanes of an 8-lane mask, as an i64."""
    i8 = ir.IntType(8)
    k = _llvm_call(builder, "llvm.ctpop.i8", i8, [builder.bitcast(mask, i8)])
    return builder.zext(k, ir.IntType(64))


@intrinsic
def bucket8(typingctx, sec, n, lst, stride, cnt):
    """Stable bucketing by vector compress: for s = 1..8, the members m < n with sec[m] == s,
    in increasing m, go to ``lst[s stride : s stride + cnt[s]]`` and their number to cnt[s].

    The WENO fast path's eight lateral stencil lists (:func:`engine.numerics.weno._bucket`).
    The scalar loop ``lst[s stride + cnt[s]] = m; cnt[s] += 1`` makes each member wait on the
    store of the one before it to the same count (about 8 cycles a member here); this takes
    eight members a step: their sectors in a vector, then for each s the compare, the
    compress of the members' numbers (``llvm.experimental.vector.compress``, one instruction
    on AVX-512; on a CPU with AVX2 only, two permutes from a table, :func:`_pack_halves`,
    because LLVM's expansion of the compress there is slower than the scalar loop), one
    8-wide store and the count advanced by the mask's population count; the eight counts stay
    in registers. The lists are the scalar
    loop's, entry for entry. Each store writes eight entries, those past the list's end are
    scratch: ``lst`` needs stride >= n + 7 (the list of s = 8 included: ``lst`` at least
    9 stride long). Members with another sector (0 or above 8) are in no list. ``sec`` is read
    under a mask up to n only. All int64, C-contiguous; no bounds check.
    """
    ok = all(
        isinstance(a, types.Array) and a.layout == "C" and a.dtype == types.int64 and a.ndim == 1
        for a in (sec, lst, cnt)
    )
    if not ok:
        return None
    sig = types.void(sec, types.intp, lst, types.intp, cnt)

    def codegen(context, builder, signature, args):
        sec_v, n_v, lst_v, stride_v, cnt_v = args
        sec_arr = context.make_array(signature.args[0])(context, builder, sec_v)
        lst_arr = context.make_array(signature.args[2])(context, builder, lst_v)
        cnt_arr = context.make_array(signature.args[4])(context, builder, cnt_v)
        ity = ir.IntType(64)
        vty = ir.VectorType(ity, LANES)
        undef = ir.Constant(vty, ir.Undefined)
        iota = ir.Constant(vty, list(range(LANES)))
        nv = _splat(builder, n_v, vty)
        counts = [cgutils.alloca_once_value(builder, ir.Constant(ity, 0)) for _ in range(8)]
        nstep = builder.udiv(builder.add(n_v, ir.Constant(ity, LANES - 1)), ir.Constant(ity, LANES))
        with cgutils.for_range(builder, nstep) as loop:
            m0 = builder.mul(loop.index, ir.Constant(ity, LANES))
            ids = builder.add(iota, _splat(builder, m0, vty))
            valid = builder.icmp_signed("<", ids, nv)
            src = builder.gep(sec_arr.data, [m0])
            secs = _masked_load(builder, src, valid, ir.Constant(vty, [0] * LANES), 8)
            for s in range(1, 9):
                mask = builder.and_(
                    builder.icmp_signed("==", secs, ir.Constant(vty, [s] * LANES)), valid
                )
                c = builder.load(counts[s - 1])
                dst = builder.gep(
                    lst_arr.data, [builder.add(builder.mul(ir.Constant(ity, s), stride_v), c)]
                )
                if HAS_AVX512:
                    builder.store(
                        _compress(builder, ids, mask, undef),
                        builder.bitcast(dst, vty.as_pointer()),
                        align=8,
                    )
                    c = builder.add(c, _popcount8(builder, mask))
                else:
                    c = _pack_halves(builder, ids, mask, dst, c)
                builder.store(c, counts[s - 1])
        for s in range(1, 9):
            builder.store(
                builder.load(counts[s - 1]), builder.gep(cnt_arr.data, [ir.Constant(ity, s)])
            )
        return context.get_dummy_value()

    return sig, codegen


def _transpose8(builder, rows, ncol):
    """Columns 0 .. ncol-1 of the 8 x 8 matrix whose rows are the 8-vectors ``rows``: pairs of
    rows interleaved, then pairs of pairs, then halves (24 shuffles for all eight columns;
    LLVM drops the ones no column needs)."""
    vi32 = ir.VectorType(ir.IntType(32), LANES)

    def shuffle(a, b, m):
        return builder.shuffle_vector(a, b, ir.Constant(vi32, m))

    a = []
    for k in range(0, LANES, 2):
        a.append(shuffle(rows[k], rows[k + 1], [0, 8, 2, 10, 4, 12, 6, 14]))  # even columns
        a.append(shuffle(rows[k], rows[k + 1], [1, 9, 3, 11, 5, 13, 7, 15]))  # odd columns
    b = []
    for g in (0, 4):  # rows 0-3, rows 4-7
        ev0, od0, ev1, od1 = a[g], a[g + 1], a[g + 2], a[g + 3]
        b.append(
            (
                shuffle(ev0, ev1, [0, 1, 8, 9, 4, 5, 12, 13]),  # columns 0 | 4
                shuffle(od0, od1, [0, 1, 8, 9, 4, 5, 12, 13]),  # columns 1 | 5
                shuffle(ev0, ev1, [2, 3, 10, 11, 6, 7, 14, 15]),  # columns 2 | 6
                shuffle(od0, od1, [2, 3, 10, 11, 6, 7, 14, 15]),  # columns 3 | 7
            )
        )
    first = [0, 1, 2, 3, 8, 9, 10, 11]
    second = [4, 5, 6, 7, 12, 13, 14, 15]
    cols = [shuffle(b[0][k], b[1][k], first) for k in range(4)]
    cols += [shuffle(b[0][k], b[1][k], second) for k in range(4)]
    return cols[:ncol]


@intrinsic
def gather_row8(typingctx, P, idx, row0, n, D, xi, zi, q0, q1, q2):
    """A neighbour row gathered eight slots a step: for r < n and j = idx[row0 + r],
    D[:, r] = (x_j - xi, z_j - zi, dx^2 + dz^2, V_j, Q_j0 - q0, Q_j1 - q1, Q_j2 - q2) from the
    packed point table P (n, 8): row j = (x, z, V, Q0, Q1, Q2, -, -), 64 bytes.

    The WENO fast path's row gather (:func:`engine.numerics.weno._gather_row`). The scalar loop
    makes seven loads and seven stores a slot; this loads the eight neighbours' whole rows (one
    64-byte vector load each), transposes them in registers (24 shuffles) and writes seven
    8-wide stores. Vector gather instructions instead were no faster here (measured: each
    issues one load an element, and this machine's microcode may slow them further). The
    differences are those of :func:`engine.numerics.neighbours.pair_vector` without the
    periodic image, each lane the same operations as the scalar loop, so the same bits; for a
    periodic box the caller passes xi = zi = 0 (x_j - 0.0 is x_j exactly) and applies the
    image to D[0], D[1] itself. The last step's stores are masked to r < n (``idx`` read
    under the same mask; a masked-off lane loads row 0, so P needs a row); D needs n columns,
    P exactly 8. C-contiguous, no bounds check.
    """
    ok = (
        isinstance(P, types.Array)
        and P.ndim == 2
        and P.layout == "C"
        and P.dtype == types.float64
        and isinstance(D, types.Array)
        and D.ndim == 2
        and D.layout == "C"
        and D.dtype == types.float64
        and isinstance(idx, types.Array)
        and idx.ndim == 1
        and idx.layout == "C"
        and idx.dtype == types.int32
    )
    if not ok:
        return None
    f8 = types.float64
    sig = types.void(P, idx, types.intp, types.intp, D, f8, f8, f8, f8, f8)

    def codegen(context, builder, signature, args):
        p_v, idx_v, row0_v, n_v, d_v, xi_v, zi_v, q0_v, q1_v, q2_v = args
        p_arr = context.make_array(signature.args[0])(context, builder, p_v)
        i_arr = context.make_array(signature.args[1])(context, builder, idx_v)
        d_arr = context.make_array(signature.args[4])(context, builder, d_v)
        ity = ir.IntType(64)
        i32 = ir.IntType(32)
        vty = ir.VectorType(ir.DoubleType(), LANES)
        vi64 = ir.VectorType(ity, LANES)
        vi32 = ir.VectorType(i32, LANES)
        zeros = ir.Constant(vi32, [0] * LANES)

        iota = ir.Constant(vi64, list(range(LANES)))
        nv = _splat(builder, n_v, vi64)
        origin = [_splat(builder, v, vty) for v in (xi_v, zi_v, q0_v, q1_v, q2_v)]
        ncol = cgutils.unpack_tuple(builder, p_arr.shape, 2)[1]
        nrow = cgutils.unpack_tuple(builder, d_arr.shape, 2)[1]
        nstep = builder.udiv(builder.add(n_v, ir.Constant(ity, LANES - 1)), ir.Constant(ity, LANES))
        with cgutils.for_range(builder, nstep) as loop:
            r0 = builder.mul(loop.index, ir.Constant(ity, LANES))
            valid = builder.icmp_signed("<", builder.add(iota, _splat(builder, r0, vi64)), nv)
            src = builder.gep(i_arr.data, [builder.add(row0_v, r0)])
            js = _masked_load(builder, src, valid, zeros, 4)
            rows = []
            for lane in range(LANES):
                j = builder.sext(builder.extract_element(js, ir.Constant(i32, lane)), ity)
                pj = builder.gep(p_arr.data, [builder.mul(j, ncol)])
                rows.append(builder.load(builder.bitcast(pj, vty.as_pointer()), align=8))
            col = _transpose8(builder, rows, 6)
            dx = builder.fsub(col[0], origin[0])
            dz = builder.fsub(col[1], origin[1])
            out = [
                dx,
                dz,
                builder.fadd(builder.fmul(dx, dx), builder.fmul(dz, dz)),
                col[2],
                builder.fsub(col[3], origin[2]),
                builder.fsub(col[4], origin[3]),
                builder.fsub(col[5], origin[4]),
            ]
            # whole 8-wide stores where D has the room (its columns beyond n are scratch),
            # masked ones only at its end: a masked store is slow on some CPUs (AMD's Zen)
            room = builder.icmp_signed("<=", builder.add(r0, ir.Constant(ity, LANES)), nrow)
            with builder.if_else(room) as (whole, masked):
                for unmasked in (True, False):
                    with whole if unmasked else masked:
                        for k, v in enumerate(out):
                            dst = builder.gep(
                                d_arr.data,
                                [builder.add(builder.mul(ir.Constant(ity, k), nrow), r0)],
                            )
                            if unmasked:
                                builder.store(v, builder.bitcast(dst, vty.as_pointer()), align=8)
                            else:
                                _masked_store(builder, v, dst, valid, 8)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def fill_cell(typingctx, cell, query, box, radii, row):
    """One cell's candidates s0 <= s < s1 for query particle p at (xp, zp), eight a step: the
    neighbour search's fill (:func:`engine.numerics.neighbours._search`). Arguments are tuples:
    ``cell`` = (xs, zs, order, s0, s1), ``query`` = (xp, zp, p), ``box`` = (Lx, Lz), ``radii``
    = (r2, in2), ``row`` = (idx, front, back). Candidate j = order[s] at (xs[s], zs[s]), j != p,
    with d2 = |r_j - r_p|^2 <= r2 goes to the row's front, idx[front], front + 1, ... if d2 <=
    in2 (in2 <= r2), else to its back, idx[back - 1], back - 2, ...: in candidate order, as the
    scalar loop puts them. Returns (front, back).

    The scalar loop's two data-dependent branches mispredict at the circle's edge (the fill
    took 3.5 times the count pass at 4h). Here the candidates' positions and numbers are masked
    vector loads, the pair vector is :func:`engine.numerics.neighbours.pair_vector`'s (the
    minimum image by its selects, in a direction whose L is > 0), the inner and outer ones are
    compressed (``llvm.experimental.vector.compress``) and written by masked stores, the outer
    ones reversed. The rows are the scalar loop's slot for slot (tested). The selects are
    ``_image``'s formula only for |d| < 1.25 L: the caller must hold every position within
    1.25 L of every other in a periodic direction (positions wrapped into the box are).

    On a CPU with AVX2 and no AVX-512, LLVM's expansion of the compress (a store and a select
    a lane) and the masked stores (microcoded on Zen 3) made this slower than the scalar loop.
    There the compress is one ``vpermd`` from a 256-entry table (:func:`_pack8`) and, while at
    least 16 free slots remain between front and back, both stores are whole vectors: they
    write free slots only, lanes past the selected ones included. The slots between the
    returned front and back are therefore free but not untouched: the caller's row must have
    as many slots as the candidates it takes (the search's count pass sizes it so).
    xs, zs float64, order int64, idx int32; C-contiguous, no bounds check; the integers int64,
    the other numbers float64.
    """
    f8 = types.float64
    ip = types.intp
    shapes = ((cell, 5), (query, 3), (box, 2), (radii, 2), (row, 3))
    if not all(isinstance(t, types.BaseTuple) and len(t) == n for t, n in shapes):
        return None
    xs, zs, order, s0, s1 = cell.types
    idx = row.types[0]
    ok = all(
        isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" for a in (xs, zs, order, idx)
    )
    ok = ok and xs.dtype == f8 and zs.dtype == f8
    ok = ok and order.dtype == types.int64 and idx.dtype == types.int32
    ints = (s0, s1, query.types[2], row.types[1], row.types[2])
    floats = (query.types[0], query.types[1], *box.types, *radii.types)
    ok = ok and all(t == ip for t in ints) and all(t == f8 for t in floats)
    if not ok:
        return None
    sig = types.UniTuple(ip, 2)(cell, query, box, radii, row)

    # the compress and the stores: AVX-512's, or AVX2's permutation table and whole stores
    avx512 = HAS_AVX512 or not HAS_AVX2

    def codegen(context, builder, signature, args):
        cell_v, query_v, box_v, radii_v, row_v = args
        xs_v, zs_v, o_v, s0_v, s1_v = cgutils.unpack_tuple(builder, cell_v, 5)
        xp_v, zp_v, p_v = cgutils.unpack_tuple(builder, query_v, 3)
        lx_v, lz_v = cgutils.unpack_tuple(builder, box_v, 2)
        r2_v, in2_v = cgutils.unpack_tuple(builder, radii_v, 2)
        idx_v, f_v, b_v = cgutils.unpack_tuple(builder, row_v, 3)
        xs_a = context.make_array(xs)(context, builder, xs_v)
        zs_a = context.make_array(zs)(context, builder, zs_v)
        o_a = context.make_array(order)(context, builder, o_v)
        idx_a = context.make_array(idx)(context, builder, idx_v)
        i64 = ir.IntType(64)
        i32 = ir.IntType(32)
        dbl = ir.DoubleType()
        vd = ir.VectorType(dbl, LANES)
        vi64 = ir.VectorType(i64, LANES)
        vi32 = ir.VectorType(i32, LANES)
        zeros = ir.Constant(vi32, [0] * LANES)

        def image(d, L):
            # neighbours._image within 1.25 L, by selects; L <= 0: d as it is
            Ls = _splat(builder, L, vd)
            half = builder.fmul(ir.Constant(vd, [0.5] * LANES), Ls)
            d1 = builder.select(builder.fcmp_ordered(">", d, half), builder.fsub(d, Ls), d)
            nhalf = builder.fmul(ir.Constant(vd, [-0.5] * LANES), Ls)
            d2_ = builder.select(builder.fcmp_ordered("<", d1, nhalf), builder.fadd(d1, Ls), d1)
            per = builder.fcmp_ordered(">", L, ir.Constant(dbl, 0.0))
            return builder.select(per, d2_, d)

        iota = ir.Constant(vi64, list(range(LANES)))
        lanes32 = ir.Constant(vi32, list(range(LANES)))
        s1v = _splat(builder, s1_v, vi64)
        xpv = _splat(builder, xp_v, vd)
        zpv = _splat(builder, zp_v, vd)
        r2v = _splat(builder, r2_v, vd)
        in2v = _splat(builder, in2_v, vd)
        pv = _splat(builder, p_v, vi64)
        front = cgutils.alloca_once_value(builder, f_v)
        back = cgutils.alloca_once_value(builder, b_v)
        nc = builder.sub(s1_v, s0_v)
        nstep = builder.sdiv(builder.add(nc, ir.Constant(i64, LANES - 1)), ir.Constant(i64, LANES))
        rev = ir.Constant(vi32, list(range(LANES - 1, -1, -1)))
        with cgutils.for_range(builder, nstep) as loop:
            s = builder.add(s0_v, builder.mul(loop.index, ir.Constant(i64, LANES)))
            valid = builder.icmp_signed("<", builder.add(iota, _splat(builder, s, vi64)), s1v)
            x8 = _masked_load(
                builder, builder.gep(xs_a.data, [s]), valid, ir.Constant(vd, [0.0] * LANES), 8
            )
            z8 = _masked_load(
                builder, builder.gep(zs_a.data, [s]), valid, ir.Constant(vd, [0.0] * LANES), 8
            )
            j8 = _masked_load(
                builder, builder.gep(o_a.data, [s]), valid, ir.Constant(vi64, [0] * LANES), 8
            )
            dx = image(builder.fsub(x8, xpv), lx_v)
            dz = image(builder.fsub(z8, zpv), lz_v)
            d2 = builder.fadd(builder.fmul(dx, dx), builder.fmul(dz, dz))
            keep = builder.and_(valid, builder.icmp_signed("!=", j8, pv))
            allm = builder.and_(keep, builder.fcmp_ordered("<=", d2, r2v))
            inm = builder.and_(allm, builder.fcmp_ordered("<=", d2, in2v))
            outm = builder.and_(allm, builder.not_(inm))
            j32 = builder.trunc(j8, vi32)
            kin = _popcount8(builder, inm)
            kout = _popcount8(builder, outm)
            f = builder.load(front)
            b = builder.load(back)
            if avx512:
                ci = _compress(builder, j32, inm, zeros)
                co = builder.shuffle_vector(_compress(builder, j32, outm, zeros), zeros, rev)
            else:
                ci = _pack8(builder, j32, inm)
                co = builder.shuffle_vector(_pack8(builder, j32, outm), zeros, rev)
            # co's lanes 8 - k .. 7 hold the k outer ones, last first: addresses back - k ..
            # back - 1
            lo = builder.sub(ir.Constant(i32, LANES), builder.trunc(kout, i32))
            dst = builder.gep(idx_a.data, [builder.sub(b, ir.Constant(i64, LANES))])
            pm = builder.icmp_signed("<", lanes32, _splat(builder, builder.trunc(kin, i32), vi32))
            sm = builder.icmp_signed(">=", lanes32, _splat(builder, lo, vi32))
            if avx512:
                _masked_store(builder, ci, builder.gep(idx_a.data, [f]), pm, 4)
                _masked_store(builder, co, dst, sm, 4)
            else:
                # whole stores while at least 16 free slots lie between the row's front and
                # back: each writes only free slots (the lanes past the selected ones are
                # overwritten later, since the row's free slots are exactly its remaining
                # candidates); masked ones near the end (a masked store is microcoded on Zen 3)
                room = builder.icmp_signed(">=", builder.sub(b, f), ir.Constant(i64, 2 * LANES))
                with builder.if_else(room) as (whole, tail):
                    with whole:
                        builder.store(
                            ci,
                            builder.bitcast(builder.gep(idx_a.data, [f]), vi32.as_pointer()),
                            align=4,
                        )
                        builder.store(co, builder.bitcast(dst, vi32.as_pointer()), align=4)
                    with tail:
                        _masked_store(builder, ci, builder.gep(idx_a.data, [f]), pm, 4)
                        _masked_store(builder, co, dst, sm, 4)
            builder.store(builder.add(f, kin), front)
            builder.store(builder.sub(b, kout), back)
        return context.make_tuple(
            builder, signature.return_type, [builder.load(front), builder.load(back)]
        )

    return sig, codegen


#: outputs of :func:`solve_gj5x8`, rows of LANES numbers (lane t of row k at out[k LANES + t]):
#: the inverses (25, row-major), the solutions (15, x[r, q] at 3 r + q), the reciprocal
#: condition numbers (1)
GJ8_INV = 0
GJ8_X = 25
GJ8_RC = 40
GJ8_ROWS = 41


@intrinsic
def solve_gj5x8(typingctx, acc, base, out):
    """:func:`engine.numerics.fit.solve_gj5` for eight systems at once, one a vector lane.

    System t's augmented matrix [A | b] (5 x 8, row-major) is ``acc[base + 40 t : base + 40 t +
    40]`` (the layout the WENO fast path sums the eight lateral stencils in); its inverse,
    solution and reciprocal condition number go to ``out`` (GJ8_ROWS * LANES, lane-major, the
    rows GJ8_*). ``acc`` is not modified. The elimination is written out at compile time on
    8-wide vectors: the pivot search and the row exchange by selects, an elimination step
    skipped for a zero factor by a select that keeps the entry, ``max`` as Numba's (the first
    if it is >= the second). Each lane therefore gets exactly solve_gj5's operations on every
    entry solve_gj5 reads again, in its order, and the same results bit for bit (tested); a
    lane whose pivot is 0 (solve_gj5 stops there and returns 0) goes on with meaningless
    numbers, never traps, and reports 0. LLVM does not vectorise the scalar form of this (one
    loop over the lanes per statement; docs/performance.md).
    """
    ok = all(
        isinstance(a, types.Array) and a.layout == "C" and a.dtype == types.float64
        for a in (acc, out)
    )
    if not ok:
        return None
    sig = types.void(acc, types.intp, out)

    def codegen(context, builder, signature, args):
        acc_v, base_v, out_v = args
        acc_arr = context.make_array(signature.args[0])(context, builder, acc_v)
        out_arr = context.make_array(signature.args[2])(context, builder, out_v)
        dty = ir.DoubleType()
        vty = ir.VectorType(dty, LANES)
        ity = ir.IntType(64)
        i32 = ir.IntType(32)
        pty = ir.VectorType(i32, LANES)
        fabs = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(vty, [vty]), "llvm.fabs.v8f64"
        )

        def _splat(builder, x):
            return ir.Constant(vty, [x] * LANES)

        def load(e):
            v = ir.Constant(vty, ir.Undefined)
            for t in range(LANES):
                off = builder.add(base_v, ir.Constant(ity, 40 * t + e))
                x = builder.load(builder.gep(acc_arr.data, [off]))
                v = builder.insert_element(v, x, ir.Constant(i32, t))
            return v

        def store(k, v):
            p = builder.gep(out_arr.data, [ir.Constant(ity, k * LANES)])
            builder.store(v, builder.bitcast(p, vty.as_pointer()), align=8)

        def absv(v):
            return builder.call(fabs, [v])

        def vmax(a, b):  # Numba's max(a, b): a if a >= b else b
            return builder.select(builder.fcmp_ordered(">=", a, b), a, b)

        A = [[load(8 * r + c) for c in range(5)] for r in range(5)]
        bq = [[load(8 * r + 5 + q) for q in range(3)] for r in range(5)]
        inv = [[_splat(builder, 1.0 if r == c else 0.0) for c in range(5)] for r in range(5)]
        zero = _splat(builder, 0.0)

        def norm1(M):  # the largest column sum of |M|, summed and compared as solve_gj5 does
            m = zero
            for c in range(5):
                s = zero
                for r in range(5):
                    s = builder.fadd(s, absv(M[r][c]))
                m = vmax(m, s)
            return m

        anorm = norm1(A)
        fail = builder.fcmp_ordered("==", anorm, zero)
        for c in range(5):
            piv = ir.Constant(pty, [c] * LANES)
            big = absv(A[c][c])
            for r in range(c + 1, 5):
                a = absv(A[r][c])
                gt = builder.fcmp_ordered(">", a, big)
                big = builder.select(gt, a, big)
                piv = builder.select(gt, ir.Constant(pty, [r] * LANES), piv)
            fail = builder.or_(fail, builder.fcmp_ordered("==", big, zero))
            for r in range(c + 1, 5):
                sw = builder.icmp_signed("==", piv, ir.Constant(pty, [r] * LANES))
                for k in range(c, 5):
                    a, b = A[c][k], A[r][k]
                    A[c][k] = builder.select(sw, b, a)
                    A[r][k] = builder.select(sw, a, b)
                for k in range(5):
                    a, b = inv[c][k], inv[r][k]
                    inv[c][k] = builder.select(sw, b, a)
                    inv[r][k] = builder.select(sw, a, b)
            d = builder.fdiv(_splat(builder, 1.0), A[c][c])
            for k in range(c + 1, 5):
                A[c][k] = builder.fmul(A[c][k], d)
            for k in range(5):
                inv[c][k] = builder.fmul(inv[c][k], d)
            for r in range(5):
                if r == c:
                    continue
                f = A[r][c]
                live = builder.fcmp_unordered("!=", f, zero)
                for k in range(c + 1, 5):
                    e = A[r][k]
                    A[r][k] = builder.select(live, builder.fsub(e, builder.fmul(f, A[c][k])), e)
                for k in range(5):
                    e = inv[r][k]
                    inv[r][k] = builder.select(live, builder.fsub(e, builder.fmul(f, inv[c][k])), e)
        inorm = norm1(inv)
        for r in range(5):
            for c in range(5):
                store(GJ8_INV + 5 * r + c, inv[r][c])
            for q in range(3):
                s = zero
                for k in range(5):
                    s = builder.fadd(s, builder.fmul(inv[r][k], bq[k][q]))
                store(GJ8_X + 3 * r + q, s)
        rc = builder.fdiv(_splat(builder, 1.0), builder.fmul(anorm, inorm))
        store(GJ8_RC, builder.select(fail, zero, rc))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def gather_cols8(typingctx, src, J, n, W, w0, B, K):
    """W[(w0 + k) B + c] = src[J[c]].flat[k] for c < n and k < K: the K numbers of each of n
    particles (rows of ``src``, C-contiguous, K numbers each) into K rows of the work array W
    (row length B), column c for particle J[c]; K a literal, 15 (the WENO coefficients,
    src (n, 3, 5)), 6 (the MUSCL gradients, (n, 3, 2)) or 8 (a packed 64-byte particle table
    (n, 8): standard SPH's partner data, :func:`engine.numerics.layer.sph.sph_rates_fast`). J is
    int64 or int32 (a neighbour row's slice of ``Rows.idx`` itself).

    The RSPH pass's gather of its partners' reconstructions
    (:func:`engine.numerics.layer.rsph._pair_rows`): the scalar loop did K loads and K stores a
    partner into K rows; this takes eight partners a
    step, loads each one's numbers as one or two vectors (15: elements 0-7 and 7-14, both within
    the particle's row; 6: a masked load; 8: the whole row), transposes them
    (:func:`_transpose8`) and writes K 8-wide stores, the last step masked to c < n. A lane
    past n reads particle 0 (J there may be stale or past the array's end), so ``src`` needs a
    row. The values are copies: the same bits.
    """
    if not isinstance(K, types.IntegerLiteral):
        return None
    k_ = K.literal_value
    if k_ not in (6, 8, 15):
        return None
    ok = (
        isinstance(src, types.Array)
        and src.layout == "C"
        and src.dtype == types.float64
        and isinstance(W, types.Array)
        and W.layout == "C"
        and W.ndim == 1
        and W.dtype == types.float64
        and isinstance(J, types.Array)
        and J.ndim == 1
        and J.layout == "C"
        and J.dtype in (types.int64, types.int32)
    )
    if not ok:
        return None
    sig = types.void(src, J, types.intp, W, types.intp, types.intp, K)

    def codegen(context, builder, signature, args):
        s_v, j_v, n_v, w_v, w0_v, b_v, _ = args
        s_a = context.make_array(signature.args[0])(context, builder, s_v)
        j_a = context.make_array(signature.args[1])(context, builder, j_v)
        w_a = context.make_array(signature.args[3])(context, builder, w_v)
        i64 = ir.IntType(64)
        vd = ir.VectorType(ir.DoubleType(), LANES)
        vi64 = ir.VectorType(i64, LANES)
        mty = ir.VectorType(ir.IntType(1), LANES)

        iota = ir.Constant(vi64, list(range(LANES)))
        nv = _splat(builder, n_v, vi64)
        six = ir.Constant(mty, [1] * 6 + [0] * 2)
        nstep = builder.udiv(builder.add(n_v, ir.Constant(i64, LANES - 1)), ir.Constant(i64, LANES))
        with cgutils.for_range(builder, nstep) as loop:
            c0 = builder.mul(loop.index, ir.Constant(i64, LANES))
            valid = builder.icmp_signed("<", builder.add(iota, _splat(builder, c0, vi64)), nv)
            lo, hi = [], []
            for lane in range(LANES):
                c = builder.add(c0, ir.Constant(i64, lane))
                inrange = builder.icmp_signed("<", c, n_v)
                # a lane past n reads row 0 (J there may be stale or unset); its stores are masked
                safe = builder.select(inrange, c, ir.Constant(i64, 0))
                j = builder.load(builder.gep(j_a.data, [safe]))
                if j.type != i64:
                    j = builder.sext(j, i64)
                j = builder.select(inrange, j, ir.Constant(i64, 0))
                base = builder.gep(s_a.data, [builder.mul(j, ir.Constant(i64, k_))])
                if k_ == 8:
                    lo.append(builder.load(builder.bitcast(base, vd.as_pointer()), align=8))
                elif k_ == 15:
                    lo.append(builder.load(builder.bitcast(base, vd.as_pointer()), align=8))
                    hi.append(
                        builder.load(
                            builder.bitcast(
                                builder.gep(base, [ir.Constant(i64, 7)]), vd.as_pointer()
                            ),
                            align=8,
                        )
                    )
                else:
                    lo.append(_masked_load(builder, base, six, ir.Constant(vd, [0.0] * LANES), 8))
            cols = _transpose8(builder, lo, min(k_, 8))
            if k_ == 15:
                cols += _transpose8(builder, hi, 8)[1:]
            # whole 8-wide stores where the block's rows have the room (entries from n on are
            # scratch), masked ones only at a row's end (slow on AMD's Zen: see gather_row8)
            room = builder.icmp_signed("<=", builder.add(c0, ir.Constant(i64, LANES)), b_v)
            with builder.if_else(room) as (whole, masked):
                for unmasked in (True, False):
                    with whole if unmasked else masked:
                        for k, v in enumerate(cols):
                            row = builder.mul(builder.add(w0_v, ir.Constant(i64, k)), b_v)
                            dst = builder.gep(w_a.data, [builder.add(row, c0)])
                            if unmasked:
                                builder.store(v, builder.bitcast(dst, vd.as_pointer()), align=8)
                            else:
                                _masked_store(builder, v, dst, valid, 8)
        return context.get_dummy_value()

    return sig, codegen
