"""The reconstruction study of paper 3.1 (Fig. 2) and of the "3.1 timing" claim.

f(x, y) = sin(pi x) sin(pi y) (eq. 20) on the periodic square [-1, 1]^2. Particles on the n x n
lattice x_i = -1 + i dx (dx = 2 / n), optionally moved by a seeded uniform perturbation in
[-eps dx, eps dx] per coordinate (eps = 0.1 in the paper). Volumes stay dx^2 (the lattice cell
each particle stands for). Each particle fits a degree-2 polynomial (eq. 21) from all neighbours
within 4 dx with h = 2 dx (the kernel's support is then exactly the neighbourhood) and evaluates
it at its lattice node shifted by (0.1, 0.1) dx: the node of the shifted reconstruction grid
closest to the particle. The error is P_i(p_i) - f(p_i); its RMS over particles is the paper's
"L2 norm" (equal volumes make the volume-weighted and plain RMS identical).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..case import ReconstructionCase
from ..fit import FIT_CODES, FORM_CODES, NCOEF, WEIGHT_CODES, fit_neighbourhood
from ..neighbours import Neighbours, build_neighbours
from ..norms import linf, rms
from ..result import Result, Snapshot

L = 2.0
ORIGIN = -1.0
H_DX = 2.0  # h = 2 dx
RADIUS_DX = 4.0  # neighbourhood radius, = the kernel support 2h


def exact(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """f = sin(pi x) sin(pi y), eq. (20)."""
    return np.sin(np.pi * x) * np.sin(np.pi * y)


@dataclass(frozen=True)
class Setup:
    """Particles, volumes, data, evaluation points and neighbour lists of one case."""

    x: np.ndarray
    y: np.ndarray
    V: np.ndarray
    f: np.ndarray  # (n, 1)
    px: np.ndarray  # evaluation points
    py: np.ndarray
    h: float
    dx: float
    nb: Neighbours


def lattice(n: int, perturbation: float = 0.0, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Lattice nodes and particle positions (wrapped into the box), row-major in (i, k)."""
    dx = L / n
    g = ORIGIN + dx * np.arange(n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    nx, ny = X.ravel(), Y.ravel()
    if perturbation > 0.0:
        rng = np.random.default_rng(seed)
        d = rng.uniform(-perturbation * dx, perturbation * dx, size=(2, nx.size))
        x = nx + d[0]
        y = ny + d[1]
    else:
        x, y = nx.copy(), ny.copy()
    x = ORIGIN + np.mod(x - ORIGIN, L)
    y = ORIGIN + np.mod(y - ORIGIN, L)
    return nx, ny, x, y


def setup(case: ReconstructionCase) -> Setup:
    eps = case.perturbation if case.layout == "perturbed" else 0.0
    nx, ny, x, y = lattice(case.n, eps, case.seed)
    dx = case.dx
    h = H_DX * dx
    nb = build_neighbours(x, y, RADIUS_DX * dx, box=(L, L), origin=(ORIGIN, ORIGIN))
    return Setup(
        x=x,
        y=y,
        V=np.full(x.size, dx * dx),
        f=exact(x, y)[:, None].copy(),
        px=nx + case.shift * dx,
        py=ny + case.shift * dx,
        h=h,
        dx=dx,
        nb=nb,
    )


def coefficients(case: ReconstructionCase, s: Setup) -> tuple[np.ndarray, np.ndarray]:
    """All particles' coefficients (n, 1, 5) in the basis x / h, and their rcond (n,)."""
    n = s.x.size
    C = np.zeros((n, 1, NCOEF))
    rc = np.zeros(n)
    fit_neighbourhood(
        s.x,
        s.y,
        s.V,
        s.f,
        s.nb.start,
        s.nb.idx,
        n,
        s.h,
        L,
        L,
        FIT_CODES[case.fit],
        FORM_CODES[case.csph_form],
        WEIGHT_CODES[case.mls_weight],
        C,
        rc,
    )
    return C, rc


def evaluate(s: Setup, C: np.ndarray) -> np.ndarray:
    """P_i(p_i) for every particle, with the minimum-image offset p_i - r_i."""
    dxp = s.px - s.x
    dyp = s.py - s.y
    dxp -= L * np.floor(dxp / L + 0.5)
    dyp -= L * np.floor(dyp / L + 0.5)
    xi, ze = dxp / s.h, dyp / s.h
    c = C[:, 0, :]
    return (
        s.f[:, 0]
        + c[:, 0] * xi
        + c[:, 1] * ze
        + c[:, 2] * xi**2
        + c[:, 3] * ze**2
        + c[:, 4] * xi * ze
    )


def run_reconstruction(case: ReconstructionCase, progress=None) -> Result:
    t0 = time.perf_counter()
    s = setup(case)
    t1 = time.perf_counter()
    C, rc = coefficients(case, s)
    t2 = time.perf_counter()
    P = evaluate(s, C)
    err = P - exact(s.px, s.py)
    failed = int(np.count_nonzero(rc == 0.0))
    row = {
        "n": case.n,
        "dx": s.dx,
        "fit": case.fit,
        "layout": case.layout,
        "l2": rms(err),
        "linf": linf(err),
        "failed_fits": failed,
        "neighbours_mean": float(np.mean(np.diff(s.nb.start))),
    }
    summary = dict(row)
    summary["rcond_min"] = float(rc.min()) if rc.size else math.nan
    timings = {"setup": t1 - t0, "coefficients": t2 - t1, "total": time.perf_counter() - t0}
    snap = Snapshot(
        step=0,
        time=0.0,
        t_hat=0.0,
        fields={"x": s.x, "z": s.y, "error": err, "rcond": rc},
        observables={"l2": row["l2"], "linf": row["linf"]},
    )
    if progress is not None:
        from ..runner import Progress, RunCancelled

        if progress(
            Progress(step=1, time=0.0, t_hat=0.0, fraction=1.0, message="coefficients done")
        ):
            raise RunCancelled("reconstruction stopped after its coefficients")
    return Result(case=case, summary=summary, table=[row], snapshots=[snap], timings=timings)


def coefficient_timings(
    cases: dict[str, ReconstructionCase], rounds: int = 5
) -> dict[str, list[float]]:
    """Seconds to compute all coefficients, per variant, interleaved round by round.

    Every variant runs on the particles and neighbour rows of the first case (same lists for
    all, as the paper's 3.1 comparison requires); a warm-up call per variant excludes Numba
    compilation. Returns the list of per-round times of each variant.
    """
    first = next(iter(cases.values()))
    s = setup(first)
    n = s.x.size
    C = np.zeros((n, 1, NCOEF))
    rc = np.zeros(n)

    def timer(case: ReconstructionCase):
        codes = (FIT_CODES[case.fit], FORM_CODES[case.csph_form], WEIGHT_CODES[case.mls_weight])

        def once() -> float:
            t0 = time.perf_counter()
            fit_neighbourhood(s.x, s.y, s.V, s.f, s.nb.start, s.nb.idx, n, s.h, L, L, *codes, C, rc)
            return time.perf_counter() - t0

        once()
        return once

    timers = {k: timer(c) for k, c in cases.items()}
    out: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for k, t in timers.items():
            out[k].append(t())
    return out
