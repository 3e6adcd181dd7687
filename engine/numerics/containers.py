"""The named containers the compiled kernels take (instead of long positional argument lists).

They are plain :func:`collections.namedtuple` types, which Numba passes to ``@njit`` functions
as heterogeneous tuples (attribute access compiles to a field load; the arrays inside stay
mutable). Each kernel's docstring says which fields it reads and which arrays it writes.

Numba pitfalls: inside a ``prange`` loop, a write through a named tuple's field
(``out.dV[i] = ...``) is silently lost (numba/numba#5872, #7135, open in 0.68), and a tuple
that holds another tuple cannot be used at all (the parallel loop's body fails to compile).
Every parallel kernel here therefore unpacks the fields it uses into local variables before its
``prange`` loop, and every container is flat: its fields are arrays and numbers (the periodic
lengths an array), and the physics values (:mod:`engine.numerics.physics`) cross into a
parallel loop one by one. The oracle tests of the rates would catch a kernel that does not.

* :class:`Points` - positions (a dimension axis first) and volumes of every particle (fluid
  first, then boundary);
* :class:`Rows` - the neighbour rows of the first ``nrow`` particles (the fluid), CSR form, with
  the periodic length of each dimension, which the pair vectors need;
* :class:`Faces` - states at the faces between fluid particles and boundary particles, filled by
  the boundary at each stage (the boundary seam of the pair loops);
* scheme and fit parameters (:class:`FitParams`, :class:`WenoParams`, :class:`RSPHParams`,
  :class:`SPHParams`) - scalars and integer codes, one compiled branch per code.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: r (dim, n) float64: positions of all particles, one C-contiguous row a coordinate (x, z in
#: 2-D; ``r[0]`` and ``r[1]`` are views, no copy); V (n,) float64: volumes
Points = namedtuple("Points", "r V")

#: start (nrow + 1,) int64, idx (npairs,) int32, ninner (nrow,) int64: CSR rows whose first
#: ninner[i] slots lie within the inner radius; L (dim,) float64: the periodic length of each
#: direction (0: open). (An array, not a tuple: Numba cannot pass a tuple inside a tuple into
#: a parallel loop's body.)
Rows = namedtuple("Rows", "start idx ninner L")

#: start (nrow + 1,) int64: row i's faces are start[i]:start[i+1], one per slot of the inner
#: part of row i whose neighbour is a boundary particle (j >= nrow), in slot order;
#: Q (nfaces, 3) float64: the conserved state (rho, rho u, rho w) on the boundary side of
#: each face, at the pair midpoint. An empty ``start`` (size 1) means no face states: the loops
#: then use the boundary particle's own state.
Faces = namedtuple("Faces", "start Q")

#: corrected SPH / MLS fit of one stencil (the reconstruction study): h the kernel's smoothing
#: length; method, form, weight the codes of :mod:`engine.numerics.fit`
FitParams = namedtuple("FitParams", "h method form weight")

#: WENO (docs/spec.md 3.3): fit codes, lam_c, lam_l the linear weights, eps and power of eq.
#: (14), scaled: sigma in the common basis x / h; stencils the code of all, central or adaptive
#: (:mod:`engine.numerics.weno`), sensor the adaptive threshold; scale the stencil radii over
#: the paper's 2h and 4h (sqrt(nc / 5): 1 for degree 2, see :func:`stencil_scale`)
WenoParams = namedtuple(
    "WenoParams", "h method form weight lam_c lam_l eps power scaled stencils sensor scale"
)


def stencil_radii(h: float, scale: float) -> tuple[float, float]:
    """The WENO stencils' radii (docs/spec.md 3.3): the central stencil's 2 h s and the lateral
    ones' 4 h s, s the degree's :func:`stencil_scale`. The one place this rule lives: the
    scheme's neighbour rows, the adaptive WENO's rows and the fits take it from here."""
    return 2.0 * h * scale, 4.0 * h * scale


def stencil_scale(nc: int) -> float:
    """Radii of a basis of nc coefficients relative to degree 2's: sqrt(nc / 5).

    Keeps the expected number of members per unknown of the paper's degree-2 stencils (their
    area grows with the square of the radius): 0.63 for degree 1, 1.34 for degree 3.
    """
    return 1.0 if nc == 5 else (nc / 5.0) ** 0.5


#: RSPH rates: recon and limiter codes, c0, rho0 of eq. (7), speed the Rusanov speed code,
#: divergence the code of the divergence form (:mod:`engine.schemes.rsph`)
RSPHParams = namedtuple("RSPHParams", "h c0 rho0 recon limiter speed divergence")

#: standard SPH rates: c0, rho0 of eq. (7), alpha, tensile (bool)
SPHParams = namedtuple("SPHParams", "h c0 rho0 alpha tensile")


def points(x: np.ndarray, z: np.ndarray, V: np.ndarray) -> Points:
    """A :class:`Points` of 2-D positions given as two coordinate arrays (copied into r)."""
    x = np.asarray(x, dtype=np.float64)
    r = np.empty((2, x.shape[0]))
    r[0] = x
    r[1] = z
    return Points(r, np.ascontiguousarray(V, dtype=np.float64))


def no_faces() -> Faces:
    """The Faces value that means "no face states"."""
    return Faces(np.zeros(1, np.int64), np.zeros((0, 3)))
