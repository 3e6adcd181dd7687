r"""Exact solution of the linearised 2-D acoustic pulse (reference for the acoustic test problem).

A fluid at rest with the linear equation of state ``p = c0^2 (rho - rho0)`` receives at ``t = 0``
the Gaussian pressure pulse ``p(r, 0) = eps exp(-r^2 / s^2)`` with zero velocity. The linearised
equations

    rho0 dv/dt = -grad p,        dp/dt = -rho0 c0^2 div v

give ``d^2p/dt^2 = c0^2 lap p`` with ``p(r, 0) = eps exp(-r^2 / s^2)``, ``dp/dt(r, 0) = 0``. The
radially symmetric solution, by the order-0 Hankel transform ``P(k) = Int_0^inf p(r) J0(k r) r dr``
(inverse ``p(r) = Int_0^inf P(k) J0(k r) k dk``), is

    p(r, t)   = eps s^2 / 2 * Int_0^inf exp(-k^2 s^2 / 4) cos(c0 k t) J0(k r) k dk,
    v_r(r, t) = eps s^2 / (2 rho0 c0) * Int_0^inf exp(-k^2 s^2 / 4) sin(c0 k t) J1(k r) k dk.

Derivation (checked term by term):

* the transform of the initial pulse is ``Int_0^inf exp(-r^2/s^2) J0(k r) r dr
  = (s^2 / 2) exp(-k^2 s^2 / 4)`` (Gradshteyn & Ryzhik 6.631.4 with nu = 0, alpha = 1/s^2);
* ``lap J0(k r) = -k^2 J0(k r)``, so ``P'' = -c0^2 k^2 P``, ``P'(0) = 0``: ``P(k, t) = P(k, 0)
  cos(c0 k t)``, which is the formula for p;
* ``d/dr J0(k r) = -k J1(k r)`` (DLMF 10.6.3), so ``rho0 dv_r/dt = -dp/dr = eps s^2/2 Int
  exp(-k^2 s^2/4) cos(c0 k t) J1(k r) k^2 dk``; integrating in time from ``v_r(r, 0) = 0`` turns
  ``cos(c0 k t)`` into ``sin(c0 k t) / (c0 k)``, which is the formula for v_r;
* the continuity equation then holds as well: ``(1/r) d(r J1(k r))/dr = k J0(k r)``
  (DLMF 10.6.2), so ``-rho0 c0^2 (1/r) d(r v_r)/dr = -eps s^2 c0 / 2 Int exp(-k^2 s^2/4)
  sin(c0 k t) J0(k r) k^2 dk = dp/dt``.

The acoustic energy ``E = Int (p^2 / (2 rho0 c0^2) + rho0 |v|^2 / 2) dA`` is conserved; by
Parseval's relation for the Hankel transform (``Int p^2 r dr = Int P^2 k dk``) it equals, at every
time, its initial value ``pi eps^2 s^2 / (4 rho0 c0^2)`` (see :func:`initial_energy`).

This is the free-space solution of the *linearised* equations: a weakly compressible simulation
differs from it by the nonlinear terms, of relative size ``eps / (rho0 c0^2)``. In a periodic box
of side L the pulse interferes with its periodic images, each of which is an exact free-space
solution centred on the image point; the reference is valid at a point x while every image's front
is still away from it, i.e. for ``c0 t <= d - 6 s`` with d the distance from x to the nearest image
centre (beyond its front a pulse decays like ``exp(-(d - c0 t)^2 / s^2)``, ``exp(-36)`` ~ 2e-16).
In 2-D the pulse leaves a slowly decaying wake behind the front (no Huygens principle), so once an
image front has passed, the image's contribution does not vanish again.

All functions work in the non-dimensional variables ``q = k s``, ``rho = r / s``,
``tau = c0 t / s``:

    p   = eps * I0(rho, tau),              I0 = 1/2 Int_0^inf exp(-q^2/4) cos(q tau) J0(q rho) q dq,
    v_r = eps / (rho0 c0) * I1(rho, tau),  I1 = 1/2 Int_0^inf exp(-q^2/4) sin(q tau) J1(q rho) q dq.

References
----------
.. [1] I. N. Sneddon, *Fourier Transforms*, McGraw-Hill, 1951, ch. 2 (Hankel transforms) and
   ch. 5 (the wave equation in cylindrical coordinates).
.. [2] C. K. W. Tam and J. C. Webb, "Dispersion-relation-preserving finite difference schemes for
   computational acoustics", J. Comput. Phys. 107 (1993) 262-281 (the Gaussian acoustic pulse
   and its Hankel-transform solution).
.. [3] I. S. Gradshteyn and I. M. Ryzhik, *Table of Integrals, Series, and Products*, 7th ed.,
   Academic Press, 2007, formula 6.631.4.
.. [4] NIST Digital Library of Mathematical Functions, https://dlmf.nist.gov/10.6 (Bessel
   recurrences and derivatives).
"""

from __future__ import annotations

import math
from functools import cache, lru_cache

import numpy as np
import numpy.typing as npt
from scipy import special

__all__ = ["energy", "initial_energy", "pressure", "radial_velocity"]

#: Upper limit of the non-dimensional wavenumber q = k s: exp(-Q_MAX^2 / 4) = 4.5e-19 < 1e-17.
Q_MAX = 13.0
#: Gauss-Legendre nodes per panel in q.
NODES_PER_PANEL = 32
#: Largest phase (q-width of a panel times the oscillation frequency rho + |tau| + 1) per panel.
PHASE_PER_PANEL = 56.0
#: Fewest panels on [0, Q_MAX] (resolves the Gaussian envelope when rho + |tau| is small).
MIN_PANELS = 2
#: Bound on the Bessel evaluations held in memory at once (one reused float64 buffer, 16 MB).
CHUNK_ELEMENTS = 1 << 21

#: Gauss-Legendre nodes per panel in r for the energy integral, and the largest panel width / s.
_R_NODES = 20
_R_PANEL = 0.5


@cache
def _legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1] (read-only, cached)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w


@lru_cache(maxsize=256)
def _q_rule(panels: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, Q_MAX]: ``panels`` equal panels of
    ``NODES_PER_PANEL`` nodes. Returns nodes q and weights w (read-only, cached)."""
    x, w = _legendre(NODES_PER_PANEL)
    h = Q_MAX / panels
    left = h * np.arange(panels)[:, None]
    q = (left + 0.5 * h * (x + 1.0)).ravel()
    wq = np.broadcast_to(0.5 * h * w, (panels, NODES_PER_PANEL)).ravel().copy()
    q.flags.writeable = False
    wq.flags.writeable = False
    return q, wq


def _hankel_integral(rho: npt.ArrayLike, tau: float, order: int) -> np.ndarray:
    r"""The non-dimensional integrals, by composite Gauss-Legendre quadrature.

    .. math::

        I_0(\rho, \tau) = \tfrac12 \int_0^\infty e^{-q^2/4} \cos(q\tau) J_0(q\rho)\, q\, dq,
        \qquad
        I_1(\rho, \tau) = \tfrac12 \int_0^\infty e^{-q^2/4} \sin(q\tau) J_1(q\rho)\, q\, dq,

    so that ``p = eps I0(r/s, c0 t/s)`` and ``v_r = eps / (rho0 c0) I1(r/s, c0 t/s)``. No shortcut
    is taken at ``tau = 0`` (the tests call this directly to check the quadrature there).

    Notes
    -----
    *Truncation.* The integral is cut at ``q = Q_MAX = 13``. Since ``|cos|, |sin|, |J0|, |J1| <= 1``
    the neglected tail is at most ``1/2 Int_Q^inf exp(-q^2/4) q dq = exp(-Q^2/4) = 4.5e-19``
    (``exp(-Q^2/4) < 1e-17`` needs only ``Q > 12.51``).

    *Oscillation.* For large arguments
    ``J_n(q rho) ~ cos(q rho - n pi/2 - pi/4) sqrt(2/(pi q rho))``, so the integrand is a sum
    of oscillations ``exp(+-i q (rho + tau))`` and ``exp(+-i q (rho - tau))`` under a smooth
    envelope: its highest frequency in q is ``omega = rho + |tau|`` (= (r + c0 |t|) / s), i.e.
    ``Q omega / (2 pi)`` periods on [0, Q], 83 for ``omega = 40``. An n-node Gauss-Legendre rule
    integrates ``exp(i omega q)`` over a panel of width h to rounding once the phase ``omega h``
    is below about ``2 n`` (Gauss needs asymptotically pi nodes per period). [0, Q] is therefore
    split into ``m = max(2, ceil(Q (omega + 1) / 56))`` equal panels of 32 nodes: at most 56
    radians of phase per panel (3.6 nodes per period), the ``+ 1`` and the minimum of 2 panels
    covering the bandwidth of the Gaussian envelope when omega is small. That is
    ``32 m`` nodes, 320 for ``omega = 40``.

    *Accuracy (measured).* Against 30-digit mpmath quadrature at 40 random points with
    ``rho + tau <= 47``: at most 3.3e-16; against a rule with 3.5 times the nodes
    (48 per panel, 24 rad per panel) on ``rho + |tau| <= 100``: at most 3e-15. Scanning the phase
    per panel with 32 nodes, the error is ~4e-16 up to 64 rad, 3e-14 at 72 and 1e-11 at 80, so
    56 keeps a margin of 30 % in phase. The Bessel functions (SciPy's Cephes ``j0``, ``j1``) are
    accurate to ~1e-16 absolute.

    *Cost.* Dominated by the Bessel evaluations, ~40 ns each: about 1 s per 100,000 points with
    ``r + c0 t <= 40 s``; memory is bounded by chunking (below).

    *Vectorisation.* Points are sorted by rho and grouped by their panel count, so every point
    uses the rule its own omega requires; each group is evaluated in chunks of at most
    ``CHUNK_ELEMENTS`` Bessel evaluations (a ``chunk x nodes`` matrix times the weight vector).

    Parameters
    ----------
    rho : array_like
        Non-dimensional radii r / s, any shape, >= 0.
    tau : float
        Non-dimensional time c0 t / s.
    order : {0, 1}
        0 for I0 (pressure), 1 for I1 (velocity).

    Returns
    -------
    numpy.ndarray
        I0 or I1, of the shape of ``rho``.
    """
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    rho = np.asarray(rho, dtype=float)
    tau = float(tau)
    flat = rho.ravel()
    out = np.empty_like(flat)
    if flat.size == 0:
        return out.reshape(rho.shape)
    bessel = special.j0 if order == 0 else special.j1
    trig = np.cos if order == 0 else np.sin
    order_idx = np.argsort(flat, kind="stable")
    sorted_rho = flat[order_idx]
    omega = sorted_rho + abs(tau)
    panels = np.maximum(MIN_PANELS, np.ceil(Q_MAX * (omega + 1.0) / PHASE_PER_PANEL)).astype(int)
    starts = np.flatnonzero(np.r_[True, panels[1:] != panels[:-1]])
    ends = np.r_[starts[1:], flat.size]
    most = _q_rule(int(panels[-1]))[0].size  # nodes of the finest rule needed
    buffer = np.empty(max(most, min(CHUNK_ELEMENTS, flat.size * most)))
    for a, b in zip(starts, ends, strict=True):
        q, wq = _q_rule(int(panels[a]))
        weight = 0.5 * wq * np.exp(-0.25 * q * q) * trig(q * tau) * q
        chunk = max(1, CHUNK_ELEMENTS // q.size)
        for i in range(a, b, chunk):
            j = min(i + chunk, b)
            arg = buffer[: (j - i) * q.size].reshape(j - i, q.size)
            np.multiply.outer(sorted_rho[i:j], q, out=arg)
            out[order_idx[i:j]] = bessel(arg, out=arg) @ weight
    return out.reshape(rho.shape)


def _check(r: npt.ArrayLike, t: float, **positive: float) -> tuple[np.ndarray, float]:
    r = np.asarray(r, dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValueError("r must be finite and >= 0")
    if not math.isfinite(t):
        raise ValueError(f"t must be finite, got {t!r}")
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return r, float(t)


def pressure(r: npt.ArrayLike, t: float, eps: float, s: float, c0: float) -> np.ndarray:
    r"""Pressure of the linearised 2-D acoustic pulse.

    .. math::

        p(r, t) = \frac{\epsilon s^2}{2} \int_0^\infty e^{-k^2 s^2/4} \cos(c_0 k t)
        J_0(k r)\, k\, dk,

    the solution of :math:`p_{tt} = c_0^2 \nabla^2 p`, :math:`p(r, 0) = \epsilon e^{-r^2/s^2}`,
    :math:`p_t(r, 0) = 0` (module docstring). Evaluated by the quadrature of
    :func:`_hankel_integral`, accurate to ~1e-15 eps; at ``t == 0`` the closed form
    ``eps exp(-r^2 / s^2)`` is returned exactly. p is even in t.

    Parameters
    ----------
    r : array_like
        Distances from the pulse centre, any shape, >= 0.
    t : float
        Time.
    eps : float
        Amplitude of the initial pressure pulse (any sign).
    s : float
        Width of the pulse, > 0 (``p(s, 0) = eps / e``).
    c0 : float
        Speed of sound, > 0.

    Returns
    -------
    numpy.ndarray
        p(r, t), of the shape of ``r`` (a NumPy scalar for a scalar r).
    """
    r, t = _check(r, t, s=s, c0=c0)
    if t == 0.0:
        return eps * np.exp(-((r / s) ** 2))
    return eps * _hankel_integral(r / s, c0 * t / s, 0)


def radial_velocity(
    r: npt.ArrayLike, t: float, eps: float, s: float, c0: float, rho0: float
) -> np.ndarray:
    r"""Radial velocity of the linearised 2-D acoustic pulse.

    .. math::

        v_r(r, t) = \frac{\epsilon s^2}{2 \rho_0 c_0} \int_0^\infty e^{-k^2 s^2/4}
        \sin(c_0 k t) J_1(k r)\, k\, dk,

    from :math:`\rho_0 \partial_t v_r = -\partial_r p`, :math:`v_r(r, 0) = 0` (module docstring).
    The velocity field is :math:`v = v_r\, \hat{x} / |x|`; :math:`v_r(0, t) = 0`. Accurate to
    ~1e-15 eps / (rho0 c0); exactly 0 at ``t == 0``. v_r is odd in t.

    Parameters
    ----------
    r : array_like
        Distances from the pulse centre, any shape, >= 0.
    t : float
        Time.
    eps : float
        Amplitude of the initial pressure pulse.
    s : float
        Width of the pulse, > 0.
    c0 : float
        Speed of sound, > 0.
    rho0 : float
        Reference density, > 0.

    Returns
    -------
    numpy.ndarray
        v_r(r, t), of the shape of ``r`` (a NumPy scalar for a scalar r).
    """
    r, t = _check(r, t, s=s, c0=c0, rho0=rho0)
    if t == 0.0:
        return np.zeros_like(r)
    return eps / (rho0 * c0) * _hankel_integral(r / s, c0 * t / s, 1)


def initial_energy(eps: float, s: float, c0: float, rho0: float) -> float:
    r"""Acoustic energy of the initial pulse, in closed form.

    .. math::

        E_0 = \int_0^\infty \frac{\epsilon^2 e^{-2 r^2/s^2}}{2 \rho_0 c_0^2}\, 2\pi r\, dr
            = \frac{\pi \epsilon^2 s^2}{4 \rho_0 c_0^2},

    using :math:`\int_0^\infty e^{-2r^2/s^2} r\, dr = s^2/4` (the velocity is zero). It is the
    energy of the free-space solution at every time (module docstring).
    """
    return math.pi * eps**2 * s**2 / (4.0 * rho0 * c0**2)


def energy(t: float, eps: float, s: float, c0: float, rho0: float, rmax: float) -> float:
    r"""Acoustic energy inside the disc r <= rmax, by quadrature in r.

    .. math::

        E(t; r_{max}) = \int_0^{r_{max}} \left( \frac{p^2}{2 \rho_0 c_0^2}
        + \frac{\rho_0 v_r^2}{2} \right) 2 \pi r\, dr.

    Composite Gauss-Legendre rule in r: equal panels no wider than ``s / 2`` with 20 nodes each.
    p and v_r are band-limited to wavenumbers ``k s <~ 13`` (their Hankel transforms carry
    ``exp(-k^2 s^2 / 4)``), so the integrand, quadratic in them, oscillates at ``k s <~ 26`` or
    at most 13 radians per panel, which 20 nodes integrate to rounding error.

    For ``rmax >= c0 |t| + 8 s`` the disc holds the whole pulse (the field beyond the front decays
    like ``exp(-(r - c0 t)^2 / s^2)``) and E equals :func:`initial_energy` to rounding error.

    Parameters
    ----------
    t : float
        Time.
    eps, s, c0, rho0 : float
        As in :func:`pressure` and :func:`radial_velocity`.
    rmax : float
        Radius of the disc, > 0.

    Returns
    -------
    float
        E(t; rmax).
    """
    _check(0.0, t, s=s, c0=c0, rho0=rho0, rmax=rmax)
    panels = max(1, math.ceil(rmax / (_R_PANEL * s)))
    x, w = _legendre(_R_NODES)
    h = rmax / panels
    r = (h * np.arange(panels)[:, None] + 0.5 * h * (x + 1.0)).ravel()
    wr = np.broadcast_to(0.5 * h * w, (panels, _R_NODES)).ravel()
    p = pressure(r, t, eps, s, c0)
    v = radial_velocity(r, t, eps, s, c0, rho0)
    density = p**2 / (2.0 * rho0 * c0**2) + 0.5 * rho0 * v**2
    return float(2.0 * math.pi * np.sum(wr * density * r))
