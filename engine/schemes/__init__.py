"""The schemes, by the name the ``scheme`` option gives them (one module each).

* ``sph`` - standard weakly compressible SPH with artificial viscosity (:mod:`.sph`);
* ``rsph`` - ALE Riemann SPH with constant, MUSCL or WENO reconstruction (:mod:`.rsph`).

Every scheme implements :class:`~engine.schemes.base.Scheme`, the interface of the
predictor-corrector in :mod:`engine.integrator`; their options are the one model
:class:`~engine.schemes.options.SchemeOptions`.
"""

from __future__ import annotations

from .base import BlowUp, Scheme
from .options import SchemeOptions
from .rsph import RSPH
from .sph import SPH

SCHEMES: dict[str, type[Scheme]] = {"sph": SPH, "rsph": RSPH}


def make_scheme(setup, options: SchemeOptions) -> Scheme:
    """The scheme ``options.scheme`` on a problem's set-up."""
    return SCHEMES[options.scheme](setup, options)


__all__ = ["SCHEMES", "BlowUp", "RSPH", "SPH", "Scheme", "SchemeOptions", "make_scheme"]
