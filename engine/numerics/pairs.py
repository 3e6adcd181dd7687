"""Half pair lists: each interacting pair's flux computed once, gathered deterministically.

The gather-form pair loops visit every pair of fluid particles twice, once from each side, and
compute the pair's flux both times. Here every pair of the rows' inner parts (|r_ij| within the
kernel support plus the Verlet skin) gets one id, owned by the row of its lower index (or by the
fluid particle, for a fluid-boundary pair):

    owner slot s of row i  (j > i, or j a boundary particle)  ->  pid[s] = its own new id
    other slot s of row i  (j < i, a fluid particle)           ->  pid[s] = the id of (j, i)

A scheme then computes each pair's terms once into an array indexed by the id (a parallel loop
over rows, each writing only its own pairs), and every particle sums its pairs' terms in its own
row's slot order (a second parallel loop, each writing only its own rates): deterministic, so 1
and 2 threads give identical bits, and the two halves of a pair are exactly opposite (mass and
momentum conserved to the round-off of the sums alone).

Because the inner part of every row is sorted by neighbour index when the pairs are built, the
owner slots of row i are its tail (the neighbours j > i, boundary particles last, since their
indices follow the fluid's), and their ids are consecutive: ``pid[ioff[i] + r] = pid[ioff[i] +
k] + (r - k)`` for r >= k, k = first_owned(idx, start[i], start[i] + ninner[i], i) - start[i]
the first owner slot's offset in the row (:func:`first_owned`). The pair loops use this
to visit only the owned slots, and the gathers to split a row into its other slots and its owned
ones, with no test of ``owner`` a slot (faster, the same bits: docs/design.md).

To find the reverse slot, the inner part of every row is sorted by neighbour index when the
pairs are built; inner membership is symmetric (the same |r_ij| from both sides), so every
non-owner slot has its owner, i in row j's owned tail. Rows taken in increasing order meet a
partner j in the order of that tail, so a cursor per partner, found by a binary search at its
first meeting in a chunk of rows and then advanced by one slot (and checked), finds the others
without a search (:func:`_build`; docs/performance.md measures it against a search a slot).
Pair ids are stored
per inner slot in the compact numbering ``ioff[i] + r`` (r < ninner[i]): 4 bytes per pair and
side.
"""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
from numba import njit, prange

#: ioff (nrow + 1,) int64: row i's inner slots are ioff[i]:ioff[i+1] in ``pid``; pid
#: (ioff[-1],) int32: the pair id of each inner slot; owner (ioff[-1],) bool: whether the
#: slot's row owns the pair; npairs: the number of pairs
Pairs = namedtuple("Pairs", "ioff pid owner npairs")


#: rows up to this long are sorted by insertion (no allocation; ~n^2/4 moves), longer ones by
#: NumPy's sort
INSERTION_MAX = 96


@njit(cache=True, inline="always", error_model="numpy")
def _insertion_sort(a, lo, hi):
    for k in range(lo + 1, hi):
        v = a[k]
        m = k - 1
        while m >= lo and a[m] > v:
            a[m + 1] = a[m]
            m -= 1
        a[m + 1] = v


@njit(cache=True, parallel=True, error_model="numpy")
def sort_inner(start, idx, ninner):
    """Sort each row's inner slots by neighbour index, in place.

    A row of the kernel support (about 56 slots at h = 2 dx) is sorted by insertion: 1.7 times
    faster than NumPy's sort there on one thread, and it allocates nothing (Numba's quicksort
    allocates its stack at each call, and the two threads' allocations contend). The order is
    the same (the indices of a row are distinct)."""
    for i in prange(start.shape[0] - 1):
        s0 = start[i]
        n = ninner[i]
        if n <= INSERTION_MAX:
            _insertion_sort(idx, s0, s0 + n)
        else:
            idx[s0 : s0 + n].sort()


@njit(cache=True, error_model="numpy")
def _find(idx, lo, hi, target):
    """Slot of ``target`` in the sorted idx[lo:hi], or -1."""
    while lo < hi:
        mid = (lo + hi) // 2
        v = idx[mid]
        if v < target:
            lo = mid + 1
        elif v > target:
            hi = mid
        else:
            return mid
    return -1


@njit(cache=True, inline="always", error_model="numpy")
def first_owned(idx, lo, hi, i):
    """The first slot s in lo..hi-1 with idx[s] > i, or hi if there is none (idx[lo:hi] sorted).

    With lo, hi row i's inner part after :func:`build_pairs` has sorted it, row i's owner slots
    are s .. hi - 1 (an absolute slot: its pair id is pid[ioff[i] + s - lo]); with i = nrow - 1,
    s is the first boundary particle's slot."""
    while lo < hi:
        mid = (lo + hi) // 2
        if idx[mid] <= i:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, parallel=True, error_model="numpy")
def _build(start, idx, ninner, nchunk):
    """Pair ids: the owner slots numbered in row-major slot order, the others looked up.

    Three parallel passes, each row writing only its own slots, so the ids are those of a
    serial numbering whatever the threads: the owner counts per row (the sorted inner part's
    tail, found by binary search); the owners' ids from their prefix sum; the reverse slots.
    """
    nrow = start.shape[0] - 1
    ioff = np.zeros(nrow + 1, np.int64)
    for i in range(nrow):
        ioff[i + 1] = ioff[i] + ninner[i]
    total = ioff[nrow]
    pid = np.empty(total, np.int32)
    owner = np.empty(total, np.bool_)
    nown = np.zeros(nrow + 1, np.int64)
    head = np.empty(nrow, np.int64)
    for i in prange(nrow):
        # owned: j > i (a boundary particle's index is >= nrow > i), the sorted part's tail
        s0 = start[i]
        e = s0 + ninner[i]
        k0 = first_owned(idx, s0, e, i)
        head[i] = k0 - s0
        nown[i + 1] = e - k0
    for i in range(nrow):
        nown[i + 1] += nown[i]
    for i in prange(nrow):
        o = ioff[i]
        hd = head[i]
        for r in range(hd):
            pid[o + r] = -1
            owner[o + r] = False
        n = nown[i] - hd
        for r in range(hd, ninner[i]):
            pid[o + r] = n + r
            owner[o + r] = True
    # The reverse slots. Row i's other slots are its sorted inner part's head (j < i), and
    # i sits in row j's owned tail; rows visited in increasing order meet j in the order of
    # that tail, so after the first meeting the next one is the slot after. Each chunk of rows
    # keeps a cursor per partner j (found by binary search at its first meeting in the chunk,
    # then advanced by one, and checked against i): one search a partner and chunk instead of
    # one a slot. The ids are the same, whatever the chunks and threads.
    nchunk = max(1, min(nrow, nchunk))
    miss = np.zeros(nchunk, np.int64)
    for c in prange(nchunk):
        lo = c * nrow // nchunk
        hi = (c + 1) * nrow // nchunk
        jmin = lo
        for i in range(lo, hi):
            if head[i] > 0:
                jmin = min(jmin, np.int64(idx[start[i]]))
        # partners far below the chunk (indices that lost their spatial order): no cursors,
        # a search a slot, so that the cursors never take more than a few chunks' room
        wide = hi - jmin > 8 * (hi - lo) + 64
        cur = np.full(1 if wide else hi - jmin, -1, np.int64)
        m = 0
        for i in range(lo, hi):
            s0 = start[i]
            o = ioff[i]
            for r in range(head[i]):
                j = np.int64(idx[s0 + r])
                sj = start[j]
                ej = sj + ninner[j]
                t = -1 if wide else cur[j - jmin]
                if t < 0 or t >= ej or idx[t] != i:
                    t = _find(idx, sj, ej, i)
                if t < 0:
                    m += 1
                else:
                    pid[o + r] = pid[ioff[j] + (t - sj)]
                    if not wide:
                        cur[j - jmin] = t + 1
        miss[c] = m
    return ioff, pid, owner, nown[nrow], miss.sum()


def build_pairs(start: np.ndarray, idx: np.ndarray, ninner: np.ndarray) -> Pairs:
    """Sort the rows' inner parts (in place) and number their pairs; see the module docstring."""
    sort_inner(start, idx, ninner)
    # chunks of the reverse-slot pass: a few a thread (the ids do not depend on them)
    ioff, pid, owner, n, missing = _build(start, idx, ninner, 16 * numba.get_num_threads())
    if missing:
        raise RuntimeError(f"{missing} pair slots without a reverse: inner parts not symmetric")
    return Pairs(ioff, pid, owner, int(n))
