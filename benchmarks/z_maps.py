"""Where the z error at high Pe comes from: static z node maps, with x converged.

An experiment, not a feature. The solver's z grid is uniform; this script replaces two of its
internals for its own run (the column geometry, and the capped flux's face coefficients, which
then take each face's own spacing) so that the nodes can follow a map z(s), s uniform on
[0, 1], with the cells' inflow volumes still integrated exactly (discrete continuity and mass
are kept: the table's last column). x is converged: 2048 quadratic stations (4096 gave the
same errors to two digits on these points). The references are converged values measured by
refinement (``benchmarks/sharp_front_reference.py`` and the plane references).

Maps (a: the strength):

- ``uniform``: z = −1 + s;
- ``bed``: z = −1 + (e^{a s} − 1)/(e^a − 1), cells e^a times finer at the bed than at the top;
- ``top``: z = −1 + s + a sin(π s)/π, finer at the free surface;
- ``both``: z = −1 + s − a sin(2π s)/(2π), finer at both ends;

and, for comparison, nodes that move with the layer (``Grid(z_grading="interface")``, starting
from the uniform ones).

    python benchmarks/z_maps.py [--num-x 2048] [--num-z 48] [--out FILE [--overwrite]]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint
from _output import add_out_options, emit, refuse_existing_out

import segjax
import segjax._numerics.flux as flux_module
import segjax._numerics.step as step_module
import segjax._solve as solve_module
from segjax import _flow

jax.config.update("jax_enable_x64", True)

REFERENCE = {  # converged I_d at c0 = 0.5
    (0.83, 19.4): 0.479965047, (3.0, 50.0): 0.953371, (30.0, 10.0): 0.987868,
    (0.3, 200.0): 0.302135, (1.0, 300.0): 0.725080, (0.1, 1000.0): 0.114620,
    (1.0, 1000.0): 0.732607, (10.0, 100.0): 0.995889, (3.0, 1000.0): 0.993950,
    (10.0, 1000.0): 0.999590,
}
MAPS = [("uniform", 0.0), ("bed", 1.5), ("bed", 3.0), ("top", 0.5), ("top", 0.8),
        ("both", 0.5), ("both", 0.8)]


def node_map(kind, a, s):
    if kind == "uniform":
        return -1.0 + s
    if kind == "bed":
        return -1.0 + np.expm1(a * s) / np.expm1(a)
    if kind == "top":
        return -1.0 + s + a * np.sin(np.pi * s) / np.pi
    if kind == "both":
        return -1.0 + s - a * np.sin(2.0 * np.pi * s) / (2.0 * np.pi)
    raise ValueError(kind)


class MappedNodes:
    """The two replaced internals, for the map in ``self.current``."""

    def __init__(self):
        self.current = ("uniform", 0.0)
        self.spacing = {}

    def geometry(self, num_z):
        s = np.linspace(0.0, 1.0, num_z + 1)
        z = node_map(*self.current, s)
        z[0], z[-1] = -1.0, 0.0
        faces = 0.5 * (z[1:] + z[:-1])
        w = _flow.normal_velocity(np.concatenate([[-1.0], faces, [0.0]]))
        self.spacing[num_z] = np.diff(z)
        return _flow.ColumnGeometry(
            dz=1.0 / num_z, z_nodes=z, inflow_volume=np.diff(w), w_faces=w[1:-1],
            shear_faces=_flow.shear_profile(faces),
            shear_intervals=np.diff(_flow.streamwise_profile(z)) / np.diff(z),
            w_bottom=float(w[0]))

    def face_coefficients(self, phi, physics, column):
        dz = jnp.asarray(self.spacing[column.w_faces.shape[0]], column.w_faces.dtype)
        dz = dz.reshape(column.w_faces.shape)
        lam_h = physics.lam * (phi * column.shear_faces)
        speed_bound = jnp.abs(column.w_faces) + jnp.abs(lam_h)
        diffusivity = jnp.maximum(physics.inv_pe, 0.5 * speed_bound * dz)
        return flux_module.FaceCoefficients(lam_h=lam_h, conductance=diffusivity / dz)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-x", type=int, default=2048)
    parser.add_argument("--num-z", type=int, default=48)
    add_out_options(parser)
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    fingerprint = solver_fingerprint()
    nodes = MappedNodes()
    original = flux_module.face_coefficients
    solve_module.column_geometry = nodes.geometry
    points = list(REFERENCE)
    lam = np.array([p[0] for p in points])
    pe = np.array([p[1] for p in points])
    reference = np.array([REFERENCE[p] for p in points])
    grid = segjax.Grid(num_x=args.num_x, num_z=args.num_z)
    rows = []
    start = time.perf_counter()
    variants = [(f"{kind} {a:g}", (kind, a), grid) for kind, a in MAPS]
    variants.append(("moving (z_grading='interface')", ("uniform", 0.0),
                     dataclasses.replace(grid, z_grading="interface")))
    for label, current, variant in variants:
        nodes.current = current
        # Mapped nodes need each face's own spacing; moving nodes carry theirs.
        patched = original if variant.z_grading == "interface" else nodes.face_coefficients
        flux_module.face_coefficients = step_module.face_coefficients = patched
        jax.clear_caches()  # the geometry is a compile-time constant
        solution = segjax.solve(lam, pe, grid=variant, warn=False)
        error = np.asarray(solution.intensity) - reference
        mass = np.max(np.abs(np.sum(np.asarray(solution.weights)
                                    * np.asarray(solution.deposit), axis=-1) - 0.5))
        rows.append(f"| {label} | " + " | ".join(f"{e:+.1e}" for e in error)
                    + f" | {int(np.sum(np.abs(error) > 1e-3))} | {mass:.0e} |")
    header = " | ".join(f"({a:g}, {b:g})" for a, b in points)
    lines = [
        f"# Static z maps, {args.num_x} × {args.num_z} (x converged), capped flux", "",
        f"Solver fingerprint {fingerprint}; command `python benchmarks/z_maps.py --num-x "
        f"{args.num_x} --num-z {args.num_z}`; {time.perf_counter() - start:.0f} s. Entries: "
        "I_d − converged I_d at (Λ, Pe); last columns: points off by more than 1e-3, and the "
        "worst mass-balance error |Σ w c(x, −1) − c0|.", "",
        f"| map | {header} | > 1e-3 | mass |",
        "|---" * (len(points) + 3) + "|",
        *rows,
    ]
    emit("\n".join(lines) + "\n", args.out)


if __name__ == "__main__":
    main()
