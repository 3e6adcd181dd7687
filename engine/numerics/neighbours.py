"""Cell-linked-list neighbour search, open or periodic (docs/spec.md 1).

The result is a compressed-sparse-row list per query particle i (gather form: each row is
written only by the thread that owns i):

    start[i] : start[i + 1]   the slots of particle i's neighbours in ``idx``
    idx[slot]                 index j of a neighbour, j != i, with |r_j - r_i| <= radius
    ninner[i]                 the first ``ninner[i]`` slots of the row are the neighbours with
                              |r_j - r_i| <= inner (the kernel support when the list is built at
                              the WENO radius 4h); the rest of the row follows

Only indices are stored (4 bytes a pair): pair vectors are recomputed on the fly with
:func:`pair_vector`, which applies the minimum image in periodic directions. At R/dx = 160 with
radius 4h this is about 65 MB for 16 million pairs.

Cells are slightly larger than the radius (relative margin 1e-9) so that round-off in the cell
index of a particle lying exactly on a cell edge can never hide a neighbour two cells away.
A periodic direction with fewer than three cells is searched as one cell, which is exact as long
as radius <= L/2 (checked).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .containers import Rows
from .simd import HAS_AVX2, HAS_AVX512, fill_cell

_CELL_MARGIN = 1.0 + 1e-9
#: pairs at |r_ij| <= radius (1 + 1e-9) count as inside: on a lattice, nodes exactly on a
#: stencil radius would otherwise be kept or dropped by the round-off in r_j - r_i (as
#: docs/spec.md 3.3 says of sector edges); squared, the margin is 2e-9
EDGE2 = 1.0 + 2e-9


@dataclass(frozen=True)
class Neighbours:
    """CSR neighbour lists; see the module docstring."""

    start: np.ndarray  # int64 (nquery + 1,)
    idx: np.ndarray  # int32 (npairs,)
    ninner: np.ndarray  # int64 (nquery,)
    radius: float
    inner: float
    box: tuple[float, float]  # periodic lengths, 0 where open

    @property
    def nquery(self) -> int:
        return self.start.shape[0] - 1

    @property
    def npairs(self) -> int:
        return int(self.idx.shape[0])

    def rows(self) -> Rows:
        """The rows as the compiled loops take them (with the box's periodic lengths)."""
        return Rows(self.start, self.idx, self.ninner, np.array(self.box, dtype=np.float64))


@njit(cache=True, inline="always", error_model="numpy")
def _image(d: float, L: float) -> float:
    """d less the multiple of L nearest to it (L > 0), d - L floor(d / L + 1/2).

    Within |d| < 1.25 L (particles kept in the box are within L of each other, plus what they
    moved since) one period is added or taken away by selects, without the division and the
    floor (a periodic pair loop spent a third of its time on them); the test of |d| is one
    branch that always goes the same way in a pair loop. These give the floor
    formula's numbers exactly except where |d| is within rounding of L / 2, where the two pick
    opposite images of the same length: pairs at least half a period apart, beyond every search
    radius (``build_neighbours`` requires the radius below half the period).
    """
    if abs(d) < 1.25 * L:
        d = d - L if d > 0.5 * L else d
        return d + L if d < -0.5 * L else d
    # np.floor, a float: math.floor returns an int, whose conversions back and forth LLVM
    # cannot vectorise on AVX2 (one scalar convert a lane in every vectorised pair loop, where
    # the selects compute this branch too)
    return d - L * np.floor(d / L + 0.5)


@njit(cache=True, inline="always", error_model="numpy")
def pair_vector_near(xi: float, zi: float, xj: float, zj: float, Lx: float, Lz: float):
    """:func:`pair_vector` for a caller that knows |x_j - x_i| < 1.25 Lx and |z_j - z_i| <
    1.25 Lz in the periodic directions (:func:`within_images`): ``_image``'s selects alone,
    the same numbers, without its far branch, which a vectorised loop would compute in every
    lane (a division and a rounding)."""
    dx = xj - xi
    dz = zj - zi
    if Lx > 0.0:
        dx = dx - Lx if dx > 0.5 * Lx else dx
        dx = dx + Lx if dx < -0.5 * Lx else dx
    if Lz > 0.0:
        dz = dz - Lz if dz > 0.5 * Lz else dz
        dz = dz + Lz if dz < -0.5 * Lz else dz
    return dx, dz


@njit(cache=True, error_model="numpy")
def spread(p):
    """max(p) - min(p) of a non-empty 1-D array in one pass, NaN if p holds a NaN: NumPy's
    ``p.max() - p.min()`` bit for bit (:func:`within_images`; the adaptive WENO's sensor floor,
    :func:`engine.numerics.weno.column_range`)."""
    lo = p[0]
    hi = p[0]
    nan = False
    for k in range(p.shape[0]):
        v = p[k]
        nan |= v != v
        lo = min(lo, v)
        hi = max(hi, v)
    return np.nan if nan else hi - lo


@njit(cache=True, error_model="numpy")
def within_images(x, z, Lx, Lz):
    """Whether every pair of these positions is within 1.25 periods of each other in each
    periodic direction (the spread of the positions below 1.25 L), so that
    :func:`pair_vector_near` gives :func:`pair_vector`'s numbers for all of them; open
    directions impose nothing, a NaN position fails. One pass a direction;
    :func:`vector_fill_exact` is the same test."""
    if x.shape[0] == 0:
        return True
    if Lx > 0.0 and not spread(x) < 1.25 * Lx:
        return False
    return not (Lz > 0.0 and not spread(z) < 1.25 * Lz)


@njit(cache=True, error_model="numpy")
def wrap_into(a, L, o):
    """a <- o + ((a - o) mod L) in place (L > 0), as NumPy's np.mod computes it: in [o, o + L]
    (o + L itself when a - o is a tiny negative number whose remainder rounds to L).

    A position already in the box, 0 < a - o < L, gets the value the formula gives, (a - o) +
    o, without the remainder; the others (counted in a first pass, listed in a second) then
    take Python's float remainder, which is NumPy's: the same numbers bit for bit (tested).
    The remainder is kept out of the main loop: in it, LLVM computes it for every element (it
    speculates the remainder out of the branch) and the loop is 50 times slower. np.subtract,
    np.mod and np.add took 0.4 ms an array of 40,000 positions; this takes about 0.03 ms."""
    n = 0
    for k in range(a.shape[0]):
        y = a[k] - o
        n += not (0.0 < y < L)
    out = np.empty(n, np.int64)
    m = 0
    for k in range(a.shape[0]):
        y = a[k] - o
        if 0.0 < y < L:
            a[k] = y + o
        else:
            out[m] = k
            m += 1
    for k in out:
        a[k] = ((a[k] - o) % L) + o


@njit(cache=True, inline="always", error_model="numpy")
def pair_vector(xi: float, zi: float, xj: float, zj: float, Lx: float, Lz: float):
    """r_j - r_i with the minimum image in each direction whose period L is > 0."""
    dx = xj - xi
    dz = zj - zi
    if Lx > 0.0:
        dx = _image(dx, Lx)
    if Lz > 0.0:
        dz = _image(dz, Lz)
    return dx, dz


@njit(cache=True, error_model="numpy")
def pack_points(x, z, V, Q, P, lo, hi):
    """P[j] = (x_j, z_j, V_j, Q_j0, Q_j1, Q_j2, -, -) for j in lo..hi-1: what the WENO fast
    paths' and the MUSCL gradients' gathers read of a neighbour, in one 64-byte row instead of
    four arrays (3-5 % of the exact reconstruction's time, docs/performance.md); the last two
    numbers are left as they are."""
    for j in range(lo, hi):
        P[j, 0] = x[j]
        P[j, 1] = z[j]
        P[j, 2] = V[j]
        P[j, 3] = Q[j, 0]
        P[j, 4] = Q[j, 1]
        P[j, 5] = Q[j, 2]


@njit(cache=True, parallel=True, error_model="numpy")
def point_table(pts, Q, nchunk):
    """The packed point table (:func:`pack_points`) of all particles of ``pts``
    (:class:`~engine.numerics.containers.Points`; one row, unused, for no particle)."""
    x = pts.r[0]
    z = pts.r[1]
    V = pts.V
    n = x.shape[0]
    P = np.empty((max(n, 1), 8))
    per = (n + nchunk - 1) // nchunk
    for c in prange(nchunk):
        pack_points(x, z, V, Q, P, c * per, min(n, (c + 1) * per))
    return P


@njit(cache=True, error_model="numpy")
def max_displacement(x, z, xref, zref, Lx, Lz):
    """max_k |r_k - r_k^ref| with the minimum image in periodic directions."""
    m = 0.0
    for k in range(x.shape[0]):
        dx, dz = pair_vector(xref[k], zref[k], x[k], z[k], Lx, Lz)
        m = max(m, dx * dx + dz * dz)
    return math.sqrt(m)


@njit(cache=True, error_model="numpy")
def _bin(x, z, x0, z0, cs_x, cs_z, ncx, ncz, periodic_x, periodic_z):
    n = x.shape[0]
    cell = np.empty(n, np.int64)
    for p in range(n):
        cx = int(math.floor((x[p] - x0) / cs_x))
        cz = int(math.floor((z[p] - z0) / cs_z))
        if periodic_x:
            cx %= ncx
        else:
            cx = min(max(cx, 0), ncx - 1)
        if periodic_z:
            cz %= ncz
        else:
            cz = min(max(cz, 0), ncz - 1)
        cell[p] = cx * ncz + cz
    counts = np.zeros(ncx * ncz + 1, np.int64)
    for p in range(n):
        counts[cell[p] + 1] += 1
    for c in range(ncx * ncz):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    order = np.empty(n, np.int64)
    for p in range(n):
        c = cell[p]
        order[fill[c]] = p
        fill[c] += 1
    return cell, counts, order


@njit(cache=True, inline="always", error_model="numpy")
def _cell_range(c, nc, periodic):
    """First and last neighbouring cell index (inclusive) along one direction."""
    if nc < 3:
        if periodic:
            return 0, nc - 1
        return max(c - 1, 0), min(c + 1, nc - 1)
    if periodic:
        return c - 1, c + 1
    return max(c - 1, 0), min(c + 1, nc - 1)


#: the cell grid of a search (:func:`_bin`): xs, zs the positions in cell order, cell (n,) each
#: particle's cell, cstart (ncells + 1,) each cell's first slot in cell order, order (n,) the
#: particle at each slot; ncx, ncz cells a direction; px, pz whether the direction is periodic
Grid = namedtuple("Grid", "xs zs cell cstart order ncx ncz px pz")


@njit(cache=True, parallel=True, error_model="numpy")
def _search(x, z, queries, grid, box, radii, rows, count_only, vec):
    """The rows of the particles ``queries`` (row i of particle queries[i]) among all
    particles at (x, z), on the cell grid ``grid`` (:class:`Grid`), ``box`` = (Lx, Lz) the
    periodic lengths, ``radii`` = (radius, inner). ``count_only``: returns each row's number of
    neighbours, writes nothing; else fills ``rows`` = (start, idx, ninner) (sized by a count
    pass): the pairs within ``inner`` first, then the others, and returns the counts filled.
    ``vec``: eight candidates a step (:func:`engine.numerics.simd.fill_cell`)."""
    xs = grid.xs
    zs = grid.zs
    cell = grid.cell
    cstart = grid.cstart
    order = grid.order
    ncx = grid.ncx
    ncz = grid.ncz
    periodic_x = grid.px
    periodic_z = grid.pz
    Lx = box[0]
    Lz = box[1]
    start = rows[0]
    idx = rows[1]
    ninner = rows[2]
    radius = radii[0]
    inner = radii[1]
    r2 = radius * radius * EDGE2
    in2 = inner * inner * EDGE2
    nquery = queries.shape[0]
    counts = np.zeros(nquery, np.int64)
    for i in prange(nquery):
        p = queries[i]  # row i belongs to particle p
        xp = x[p]
        zp = z[p]
        ci = cell[p] // ncz
        ki = cell[p] % ncz
        xlo, xhi = _cell_range(ci, ncx, periodic_x)
        zlo, zhi = _cell_range(ki, ncz, periodic_z)
        front = 0
        back = 0
        if not count_only:
            front = start[i]
            back = start[i + 1]
        nin = 0
        nall = 0
        for cxx in range(xlo, xhi + 1):
            cx = cxx % ncx
            for czz in range(zlo, zhi + 1):
                cz = czz % ncz
                c = cx * ncz + cz
                if count_only:
                    # the cell's coordinates are contiguous (xs, zs in cell order): a loop
                    # without a branch or a gather, which LLVM vectorises
                    for s in range(cstart[c], cstart[c + 1]):
                        dx, dz = pair_vector(xp, zp, xs[s], zs[s], Lx, Lz)
                        nall += dx * dx + dz * dz <= r2
                    continue
                if vec:
                    # eight candidates a step, by vector compress (engine.numerics.simd)
                    f2, b2 = fill_cell(
                        (xs, zs, order, cstart[c], cstart[c + 1]),
                        (xp, zp, p),
                        (Lx, Lz),
                        (r2, in2),
                        (idx, front, back),
                    )
                    nin += f2 - front
                    nall += (f2 - front) + (back - b2)
                    front = f2
                    back = b2
                    continue
                for s in range(cstart[c], cstart[c + 1]):
                    j = order[s]
                    if j == p:
                        continue
                    dx, dz = pair_vector(xp, zp, xs[s], zs[s], Lx, Lz)
                    d2 = dx * dx + dz * dz
                    if d2 <= r2:
                        nall += 1
                        if d2 <= in2:
                            idx[front] = j
                            front += 1
                            nin += 1
                        else:
                            back -= 1
                            idx[back] = j
        if count_only:
            nall -= 1  # the query itself (distance 0, in its own cell, visited once)
        counts[i] = nall
        if not count_only:
            ninner[i] = nin
    return counts


def vector_fill_exact(x: np.ndarray, z: np.ndarray, box: tuple[float, float]) -> bool:
    """Whether the vector fill (:func:`engine.numerics.simd.fill_cell`) gives these positions'
    rows exactly: its minimum image, ``_image``'s selects, holds for |d| < 1.25 L, so in each
    periodic direction the positions must spread over less than 1.25 periods (positions kept
    in the box always do). Open directions impose nothing."""
    return bool(within_images(x, z, float(box[0]), float(box[1])))


def build_neighbours(
    x: np.ndarray,
    z: np.ndarray,
    radius: float,
    *,
    inner: float | None = None,
    nquery: int | None = None,
    box: tuple[float, float] = (0.0, 0.0),
    origin: tuple[float, float] = (0.0, 0.0),
    queries: np.ndarray | None = None,
    vector_fill: bool | None = None,
) -> Neighbours:
    """Neighbours of particles ``0 .. nquery-1`` (or of ``queries``) among all particles.

    Parameters
    ----------
    x, z : (n,) float64 positions.
    radius : search radius (pairs with |r_ij| <= radius are kept).
    inner : radius of the leading part of each row (defaults to ``radius``).
    nquery : number of leading particles to build rows for (default all): in the vortex only
        fluid particles need rows, dummies only appear as neighbours.
    queries : instead of ``nquery``, the particles (int64 indices) to build rows for: row k
        belongs to particle ``queries[k]`` (e.g. the few that need WENO's lateral stencils).
    box : periodic lengths (Lx, Lz); 0 for an open direction.
    origin : lower corner of the periodic box (ignored in open directions).
    vector_fill : fill the rows eight candidates a step (:func:`engine.numerics.simd.fill_cell`)
        or by the scalar loop (False: the reference the tests compare it with); True takes the
        vector fill wherever its minimum image is exact (:func:`vector_fill_exact`) and the
        scalar loop elsewhere; None (the default) does the same on a CPU with AVX-512 or AVX2
        and takes the scalar loop on others. Same rows either way, slot for slot.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    z = np.ascontiguousarray(z, dtype=np.float64)
    n = x.shape[0]
    if z.shape != (n,):
        raise ValueError("x and z must have the same shape")
    if queries is not None:
        queries = np.ascontiguousarray(queries, dtype=np.int64)
        if queries.ndim != 1 or (queries.size and not (0 <= queries.min() <= queries.max() < n)):
            raise ValueError(f"queries must be particle indices in [0, {n})")
    else:
        nquery = n if nquery is None else int(nquery)
        if not 0 <= nquery <= n:
            raise ValueError(f"nquery must be in [0, {n}], got {nquery}")
        queries = np.arange(nquery, dtype=np.int64)
    nquery = queries.size
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if not (np.isfinite(x).all() and np.isfinite(z).all()):
        raise ValueError("particle positions must be finite")
    inner = radius if inner is None else float(inner)
    if not 0.0 <= inner <= radius:
        raise ValueError(f"inner must be in [0, radius], got {inner}")
    Lx, Lz = float(box[0]), float(box[1])
    cs = radius * _CELL_MARGIN * _CELL_MARGIN  # covers the EDGE2 margin too
    geom = []
    for L, o, p in ((Lx, origin[0], x), (Lz, origin[1], z)):
        if L > 0.0:
            if radius * _CELL_MARGIN > 0.5 * L:
                raise ValueError(f"radius {radius} exceeds half the period {L}")
            nc = int(L // cs)
            if nc < 3:
                nc = 1
            geom.append((float(o), L / nc, nc, True))
        else:
            lo = float(p.min()) if n else 0.0
            hi = float(p.max()) if n else 0.0
            # a sparse cloud in a wide box would make most cells empty: cap the cells per
            # direction near 2 sqrt(n) by enlarging them (never below the radius)
            cap = int(2.0 * math.sqrt(n)) + 2
            cs_dir = max(cs, (hi - lo) / (cap - 1) * _CELL_MARGIN)
            nc = int((hi - lo) // cs_dir) + 1
            geom.append((lo, cs_dir, nc, False))
    (x0, csx, ncx, px), (z0, csz, ncz, pz) = geom
    cell, cstart, order = _bin(x, z, x0, z0, csx, csz, ncx, ncz, px, pz)
    xs = x[order]  # the positions in cell order: each cell's are contiguous
    zs = z[order]
    exact = vector_fill_exact(x, z, (Lx, Lz))
    # by default the vector fill where the CPU has AVX-512 or AVX2 (its AVX2 form packs by a
    # permutation table and stores whole vectors: LLVM's own expansion of the compress and the
    # masked stores were slower than the scalar loop on an AMD EPYC, docs/performance.md)
    vec = (
        (exact and (HAS_AVX512 or HAS_AVX2)) if vector_fill is None else bool(vector_fill) and exact
    )
    grid = Grid(xs, zs, cell, cstart, order, ncx, ncz, px, pz)
    dummy_i64 = np.zeros(1, np.int64)
    dummy = (dummy_i64, np.zeros(1, np.int32), dummy_i64)
    counts = _search(x, z, queries, grid, (Lx, Lz), (radius, inner), dummy, True, False)
    start = np.zeros(nquery + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    idx = np.empty(int(start[-1]), np.int32)
    ninner = np.zeros(nquery, np.int64)
    filled = _search(
        x, z, queries, grid, (Lx, Lz), (radius, inner), (start, idx, ninner), False, vec
    )
    # every slot taken: the vector fill's whole stores leave free slots written (simd.fill_cell)
    if not np.array_equal(filled, counts):
        bad = int(np.flatnonzero(filled != counts)[0])
        raise RuntimeError(
            f"neighbour search: row {bad} filled {int(filled[bad])} of its {int(counts[bad])} "
            "slots (the count and fill passes disagree: non-finite positions?)"
        )
    return Neighbours(start, idx, ninner, float(radius), inner, (Lx, Lz))


def brute_force_neighbours(x, z, radius, *, nquery=None, box=(0.0, 0.0)) -> list[set[int]]:
    """Oracle for tests: the set of neighbours of each query particle, O(n^2) in NumPy."""
    n = len(x)
    nquery = n if nquery is None else nquery
    out = []
    for i in range(nquery):
        dx = x - x[i]
        dz = z - z[i]
        if box[0] > 0:
            dx -= box[0] * np.floor(dx / box[0] + 0.5)
        if box[1] > 0:
            dz -= box[1] * np.floor(dz / box[1] + 0.5)
        near = np.flatnonzero(dx * dx + dz * dz <= radius * radius * EDGE2)
        out.append(set(int(j) for j in near if j != i))
    return out
