"""The named containers the compiled kernels take (instead of long positional argument lists).

They are plain :func:`collections.namedtuple` types, which Numba passes to ``@njit`` functions
as heterogeneous tuples (attribute access compiles to a field load; the arrays inside stay
mutable). Each kernel's docstring says which fields it reads and which arrays it writes.

Numba pitfall: inside a ``prange`` loop, a write through a named tuple's field
(``out.dV[i] = ...``) is silently lost (numba/numba#5872, #7135, open in 0.68). Every parallel
kernel here therefore unpacks the fields it uses into local variables before its ``prange``
loop; the oracle tests of the rates would catch a kernel that does not.

* :class:`Points` - positions and volumes of every particle (fluid first, then boundary);
* :class:`Rows` - the neighbour rows of the first ``nrow`` particles (the fluid), CSR form, with
  the periodic lengths the pair vectors need;
* :class:`Faces` - states at the faces between fluid particles and boundary particles, filled by
  the boundary at each stage (the boundary seam of the pair loops);
* scheme and fit parameters (:class:`FitParams`, :class:`WenoParams`, :class:`RSPHParams`,
  :class:`SPHParams`) - scalars and integer codes, one compiled branch per code.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: x, z, V: (n,) float64 arrays of all particles
Points = namedtuple("Points", "x z V")

#: start (nrow + 1,) int64, idx (npairs,) int32, ninner (nrow,) int64: CSR rows whose first
#: ninner[i] slots lie within the inner radius; Lx, Lz: periodic lengths (0: open)
Rows = namedtuple("Rows", "start idx ninner Lx Lz")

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


def no_faces() -> Faces:
    """The Faces value that means "no face states"."""
    return Faces(np.zeros(1, np.int64), np.zeros((0, 3)))
