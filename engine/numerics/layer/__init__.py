"""The pair layer: every compiled pass over particle pairs, with the physics as values.

* :mod:`.rsph` - ALE Riemann SPH: the full-list oracle, the half-pair passes (vectorised and
  scalar), the gather, the corrected divergence forms, the renormalisation and the faces;
* :mod:`.sph` - standard SPH: the full-list oracle and the packed, vectorised pass;
* :mod:`.forces` - the body force.

The per-pair physics the passes take (the Riemann solver, the equation of state, the
viscosity, the wall rule) are values of :mod:`engine.numerics.physics` and
:mod:`engine.numerics.riemann`, chosen once per run by a scheme and bound into each loop by
Numba's type specialisation. The schemes (:mod:`engine.schemes`) conduct: per stage they fill
the state and the faces and call these passes; they hold no pair loop of their own.
"""
