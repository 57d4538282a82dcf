"""The face flux of the z operator and its assembly into the net flux G of each dual cell.

At each interior face (v = c − c0 the departure from the feed, c_f = c0 + v_f):

    F_f = w_f v_f − Λ h_f c_f (1 − c_f) − (1/Pe + ε_f)(v_{i+1} − v_i)/Δz,
    v_f = (v_i + v_{i+1})/2,   ε_f = max(0, (|w_f| + |Λ| h_f) Δz / 2 − 1/Pe).

|w| + |Λ| h bounds the characteristic speed w − Λ h (1 − 2c) for every c in [0, 1], so ε_f
is zero wherever the cell Péclet number Pe (|w| + |Λ| h) Δz is below 2 (central, second
order) and caps it at 2 where the grid cannot resolve a layer. Capped, the flux is monotone
in both neighbours for all states, and the backward-Euler step is bounded. (Taking the speed
at the face state instead fails: across a front from c = 0 to 1 the face value 1/2 has zero
segregation speed, and the field overshoots by several per cent.) The bottom face carries only
w(−1) v_0 (the boundary condition removes segregation and diffusion there); the top face none.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .column import Column, Physics


class FaceCoefficients(NamedTuple):
    """The parts of the face flux that do not depend on the state, at one station.

    Attributes:
        lam_h: Λ h_f = Λ (1 − x) H(z_f).
        conductance: (1/Pe + ε_f) / Δz, with ε_f the numerical diffusion (module docstring).
    """

    lam_h: jnp.ndarray
    conductance: jnp.ndarray


def face_coefficients(phi, physics: Physics, column: Column) -> FaceCoefficients:
    """Λ h_f and (1/Pe + ε_f)/Δz at 1 − x = ``phi`` (computed once per station)."""
    lam_h = physics.lam * (phi * column.shear_faces)
    # |a| ≤ |w| + |Λ h| for every c in [0, 1] (a = ∂(w c − Λ h c(1 − c))/∂c): with this
    # bound the flux is monotone (non-decreasing in v_left, non-increasing in v_right) for
    # all states, not only the current one, which is what makes the implicit step bounded.
    speed_bound = jnp.abs(column.w_faces) + jnp.abs(lam_h)
    diffusivity = jnp.maximum(physics.inv_pe, 0.5 * speed_bound * column.dz)  # 1/Pe + ε_f
    return FaceCoefficients(lam_h=lam_h, conductance=diffusivity / column.dz)


def cell_peclet(column: Column, physics: Physics, phi, *, segregation=True):
    """The largest cell Péclet number Pe (|w_f| + |Λ| h_f) Δz_f of each column at 1 − x =
    ``phi``, shape (B,), for batch-last arrays (faces (N_z, 1) or (N_z, B), physics (1, B)).

    |w| + |Λ| h bounds the characteristic speed (see :func:`face_coefficients`): above 2 the
    capped flux adds diffusion. ``segregation=False`` counts |w| only (the fitted flux, exact
    for segregation at any cell Péclet number)."""
    speed = jnp.abs(column.w_faces)
    if segregation:
        speed = speed + jnp.abs(physics.lam) * (phi * column.shear_faces)
    return jnp.max(speed * column.dz, axis=0) / physics.inv_pe[0]


def face_flux(v_left, v_right, phi, physics: Physics, column: Column,
              coefficients: FaceCoefficients | None = None):
    """Interior face fluxes F_f (v form) at 1 − x = ``phi`` and their derivatives.

    ``coefficients`` (from :func:`face_coefficients` at the same ``phi``) may be passed to
    reuse them across Newton iterations. Returns ``(F, ∂F/∂v_left, ∂F/∂v_right)``, each of
    the broadcast shape of the faces: (N_z,) for one column, (N_z, B) for a batch.
    """
    if coefficients is None:
        coefficients = face_coefficients(phi, physics, column)
    lam_h, conductance = coefficients
    v_face = 0.5 * (v_left + v_right)
    slope = (1.0 - 2.0 * physics.c0) - 2.0 * v_face  # 1 − 2 c_f
    speed = column.w_faces - lam_h * slope  # a_f = ∂(w c − Λ h c(1 − c))/∂c at c_f
    mobility = physics.c0 * (1.0 - physics.c0) + v_face * (slope + v_face)  # c_f (1 − c_f)
    flux = column.w_faces * v_face - lam_h * mobility - conductance * (v_right - v_left)
    return flux, 0.5 * speed + conductance, 0.5 * speed - conductance


def divergence(v, phi, physics: Physics, column: Column,
               coefficients: FaceCoefficients | None = None):
    """Net flux out of each dual cell G_i = F_{i+1/2} − F_{i−1/2} and its tridiagonal
    Jacobian ``(lower, diagonal, upper)``, each of the shape of ``v``: (N_z + 1,) or
    (N_z + 1, B), z first."""
    flux, d_left, d_right = face_flux(v[:-1], v[1:], phi, physics, column, coefficients)
    zero = jnp.zeros_like(v[:1])
    outflow = column.w_bottom * v[:1]
    value = jnp.concatenate([flux, zero]) - jnp.concatenate([outflow, flux])
    diagonal = (jnp.concatenate([d_left, zero])
                - jnp.concatenate([zero + column.w_bottom, d_right]))
    upper = jnp.concatenate([d_right, zero])
    lower = jnp.concatenate([zero, -d_left])
    return value, (lower, diagonal, upper)
