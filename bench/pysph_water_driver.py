"""Run one of PySPH's water examples at a given particle spacing and record what bench.pysph_water
compares. Runs under PySPH's interpreter (its own virtual environment), never wenosph's: it imports
numpy and pysph only.

    <pysph-venv>/bin/python bench/pysph_water_driver.py --case dam --scheme wcsph --dx 0.04 \
        --tf 0.9 --out run.npz [--sample 0.005] [--max-steps N] [--warm 20]

Cases (PySPH 1.0b2's examples, run as they are set up, with two changes that make the spacing a
parameter, both made to the particle arrays after the example has built them):

- ``dam``: ``pysph.examples.dam_break_2d`` (a 1 x 2 column in a 4 x 4 tank, g = 9.81);
- ``buchner``: ``pysph.examples.dam_break.db_2d_buchner`` (a 2 x 1 column in a 5.366 x 3 tank);
- ``tank``: ``pysph.examples.hydrostatic_tank`` (water 0.9 deep in a 2 wide tank, g = 1, Adami's
  wall condition, gravity ramped in over t = 1).

The two examples' blocks (``get_2d_block`` shifted by dx) hold one row and one column more than
the nominal column (1 + dx wide and 2 + dx high for the Martin and Moyce column, measured from the
walls' faces half a spacing inside their innermost layer); the driver removes them, so that both
codes start from the same column (``--example-column`` keeps the example's). The two dam breaks
build their particles with the mass dx0^2 rho0 and the smoothing length
1.3 dx0 of the module's default spacing dx0 = 0.03 whatever ``--dx`` says (the scheme itself is
configured with ``--dx``), so at another spacing their columns would carry the wrong mass. Here
every particle's mass is set to dx^2 rho0 and its h to hdx dx after the example has built them.
The hydrostatic tank reads its spacing from module constants, which are set before it runs.

What is recorded (numpy .npz; ``meta`` is a JSON string):
- every ``--sample`` seconds of simulated time: t; the fluid's largest x; the largest speed; for
  ``buchner`` the fluid particles within ``--probe-radius`` of the probe (x, y, p, rho, ragged,
  with offsets) so that the probe pressure is evaluated in wenosph's environment by the same
  operator as its own runs;
- the same three, as text lines, in ``<out>.series`` as they are sampled (what is left if PySPH
  crashes: a particle leaving its neighbour search's domain ends it with a segmentation fault);
- at the end: every fluid particle's x, y, u, v, p, rho and the boundary's x, y;
- ``meta``: particle counts, steps, the wall-clock seconds of the steps after the first
  ``--warm`` (code generation and compilation excluded) with the recorder's own time taken out,
  the steps they cover, and the time step.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from pysph.solver.tools import Tool


class Recorder(Tool):
    def __init__(self, app, sample: float, warm: int, probe, radius: float, series: str):
        self.app, self.sample, self.warm = app, sample, warm
        self.series = open(series, "w")  # the samples as they come: what a crash leaves
        self.probe, self.radius = probe, radius
        self.next = 0.0
        self.rows: list[tuple[float, float, float]] = []
        self.near: list[np.ndarray] = []
        self.t0 = None
        self.steps0 = 0
        self.own = 0.0
        self.t_end = None
        self.dts: list[float] = []

    def _fluid(self, solver):
        return next(a for a in solver.particles if a.name == "fluid")

    def post_step(self, solver):
        now = time.perf_counter()
        if solver.count == self.warm:
            self.t0, self.steps0, self.own = now, solver.count, 0.0
        self.dts.append(solver.dt)
        if solver.t + 1e-12 >= self.next:
            f = self._fluid(solver)
            speed = float(np.sqrt(f.u**2 + f.v**2).max()) if f.get_number_of_particles() else 0.0
            self.rows.append((solver.t, float(f.x.max()), speed))
            self.series.write(f"{float(solver.t)!r} {self.rows[-1][1]!r} {speed!r}\n")
            self.series.flush()
            if self.probe is not None:
                r = np.hypot(f.x - self.probe[0], f.y - self.probe[1])
                k = r < self.radius
                self.near.append(np.stack([f.x[k], f.y[k], f.p[k], f.rho[k]]))
            self.next += self.sample
        self.t_end = time.perf_counter()
        if self.t0 is not None:
            self.own += self.t_end - now


def dam_app(base, dx: float, hdx: float, rho0: float, column, recorder_args):
    class App(base):
        def create_particles(self):
            arrays = super().create_particles()
            for a in arrays:
                a.m[:] = dx * dx * rho0
                a.h[:] = hdx * dx
            if column is not None:  # the nominal block: cells inside [dx/2, dx/2 + W] x [.., H]
                f = next(a for a in arrays if a.name == "fluid")
                w, hh = column
                out = np.flatnonzero((f.x > 0.5 * dx + w) | (f.y > 0.5 * dx + hh))
                f.remove_particles(out.astype(np.uint32))
            return arrays

        def create_tools(self):
            self.recorder = Recorder(self, *recorder_args)
            return [self.recorder]

    return App


def tank_app(dx: float, recorder_args):
    from pysph.examples import hydrostatic_tank as ht

    # the example's spacing-dependent constants, recomputed from its own formulas for this dx
    ht.dx = dx
    ht.nx = round(ht.Lx / dx)
    ht.ghost_extent = 5.5 * dx
    ht.h0 = ht.hdx * dx
    dt_cfl = 0.25 * ht.h0 / (ht.c0 + ht.Vmax)
    dt_viscous = 0.125 * ht.h0**2 / ht.nu
    dt_force = 0.25 * np.sqrt(ht.h0 / abs(ht.gy))
    ht.dt = 0.75 * min(dt_cfl, dt_viscous, dt_force)

    class App(ht.HydrostaticTank):
        def create_tools(self):
            self.recorder = Recorder(self, *recorder_args)
            return [self.recorder]

    return App


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=["dam", "buchner", "tank"], required=True)
    ap.add_argument("--scheme", choices=["wcsph", "edac"], default="wcsph")
    ap.add_argument("--dx", type=float, required=True)
    ap.add_argument("--tf", type=float, required=True)
    ap.add_argument("--sample", type=float, default=0.005)
    ap.add_argument("--max-steps", type=int, default=0)
    ap.add_argument("--warm", type=int, default=20)
    ap.add_argument("--probe-radius", type=float, default=0.0)
    ap.add_argument(
        "--example-column",
        action="store_true",
        help="keep the example's block, one spacing wider and taller than the nominal column",
    )
    ap.add_argument("--out", required=True)
    ap.add_argument("--dir", required=True, help="PySPH's output directory (scratch)")
    a = ap.parse_args(argv)

    probe = None
    if a.case == "tank":
        App = tank_app(a.dx, (a.sample, a.warm, None, 0.0, a.out + ".series"))
        extra = ["--bc-type", "1"]
        hdx, rho0 = 1.2, 1000.0
    else:
        if a.case == "dam":
            from pysph.examples import dam_break_2d as mod

            base = mod.DamBreak2D
        else:
            from pysph.examples.dam_break import db_2d_buchner as mod

            base = mod.DamBreak2DBuchner
            # the example's probe: the far wall's inner layer, 0.2 H above the bottom's
            probe = (mod.container_width, 0.2 * mod.fluid_column_height)
        hdx, rho0 = mod.hdx, mod.ro
        rec = (a.sample, a.warm, probe, a.probe_radius, a.out + ".series")
        column = None if a.example_column else (mod.fluid_column_width, mod.fluid_column_height)
        App = dam_app(base, a.dx, hdx, rho0, column, rec)
        extra = ["--scheme", a.scheme, "--dx", str(a.dx)]
    app = App(fname=f"{a.case}_{a.scheme}")
    argv_ = extra + ["--tf", str(a.tf), "-d", a.dir, "--disable-output", "-q"]
    if a.max_steps:
        argv_ += ["--max-steps", str(a.max_steps)]
    app.run(argv_)
    rec = app.recorder
    solver = app.solver
    f = next(p for p in solver.particles if p.name == "fluid")
    b = next(p for p in solver.particles if p.name != "fluid")
    steps = solver.count - rec.steps0
    meta = {
        "case": a.case,
        "scheme": a.scheme if a.case != "tank" else "adami",
        "dx": a.dx,
        "hdx": hdx,
        "n_fluid": int(f.get_number_of_particles()),
        "n_boundary": int(b.get_number_of_particles()),
        "steps": int(solver.count),
        "t_final": float(solver.t),
        "timed_steps": int(steps),
        "timed_seconds": (rec.t_end - rec.t0 - rec.own) if rec.t0 is not None else float("nan"),
        "dt_mean": float(np.mean(rec.dts)) if rec.dts else float("nan"),
        "probe": probe,
    }
    rows = np.asarray(rec.rows, dtype=float).reshape(-1, 3)
    near = rec.near
    offsets = np.cumsum([0] + [n.shape[1] for n in near])
    np.savez(
        a.out,
        meta=json.dumps(meta),
        t=rows[:, 0],
        x_max=rows[:, 1],
        speed=rows[:, 2],
        near=np.concatenate(near, axis=1) if near else np.zeros((4, 0)),
        near_offsets=offsets,
        x=f.x,
        y=f.y,
        u=f.u,
        v=f.v,
        p=f.p,
        rho=f.rho,
        bx=b.x,
        by=b.y,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
