"""The five empirical scaling constants of the kinematic laws (eqs. 8–10).

    |S| = C_S d_s ln R                        percolation length, m        (eq. 8)
    δ   = C_δ d̄ Q^{β_δ}                       flowing-layer depth, m        (eq. 9)
    D   = C_D sqrt(g d̄³) (d̄/δ)² Q^{β_D}       diffusion coefficient, m²/s  (eq. 10)

with d̄ = (d_s + d_l)/2, R = d_l/d_s and Q = q / sqrt(g d̄³). The defaults are the paper's
values, fitted to DEM simulations of glass spheres (ρ = 2500 kg/m³, 1–4 mm).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from ._validate import check_range

GRAVITY = 9.81
"""Gravitational acceleration used by the paper, m/s²."""


class ScalingConstants(NamedTuple):
    """The constants (C_S, C_δ, β_δ, C_D, β_D) of eqs. 8–10, all dimensionless.

    A NamedTuple, hence a JAX pytree: it can be passed through ``jit``, ``vmap`` and ``grad``
    (``jax.grad(f)(ScalingConstants())`` returns a ``ScalingConstants`` of derivatives).

    Attributes:
        C_S: prefactor of the percolation length |S| = C_S d_s ln R (paper: 0.26).
        C_delta: prefactor of the flowing-layer depth δ = C_δ d̄ Q^β_δ (paper: 4.10).
        beta_delta: exponent of Q in δ (paper: 0.35).
        C_D: prefactor of the diffusion coefficient (paper: 0.055).
        beta_D: exponent of Q in D (paper: 1.42).
    """

    C_S: float = 0.26
    C_delta: float = 4.10
    beta_delta: float = 0.35
    C_D: float = 0.055
    beta_D: float = 1.42

    def as_array(self) -> jnp.ndarray:
        """The five constants stacked in field order, shape (5,)."""
        return jnp.stack([jnp.asarray(v) for v in self])

    @classmethod
    def from_array(cls, values) -> ScalingConstants:
        """Inverse of :meth:`as_array`: five values in the order of ``CONSTANT_NAMES``."""
        if jnp.shape(values) != (5,):
            raise ValueError("ScalingConstants.from_array needs five values (C_S, C_delta, "
                             f"beta_delta, C_D, beta_D); got the shape {jnp.shape(values)}")
        return cls(*(values[i] for i in range(5)))


PAPER_CONSTANTS = ScalingConstants()
"""The paper's constants: C_S = 0.26, C_δ = 4.10, β_δ = 0.35, C_D = 0.055, β_D = 1.42."""

CONSTANT_NAMES = ScalingConstants._fields
"""The field names in order: ('C_S', 'C_delta', 'beta_delta', 'C_D', 'beta_D')."""


POSITIVE_CONSTANTS = ("C_S", "C_delta", "C_D")
"""The prefactors, positive in the model (|S|, δ and D are > 0); the exponents may take any
finite value."""


def check_constants(constants, name="constants", positive=POSITIVE_CONSTANTS
                    ) -> ScalingConstants:
    """``constants`` (None: the paper's) as :class:`ScalingConstants`, checked: a ValueError
    names (as ``name``) a field that is not finite or one of ``positive`` that is not > 0.
    Traced fields (under ``jit`` or ``grad``) pass unchecked."""
    if constants is None:
        return PAPER_CONSTANTS
    if not isinstance(constants, ScalingConstants):
        hint = (" (from a mapping: segjax.ScalingConstants(**values))"
                if isinstance(constants, dict) else "")
        raise ValueError(f"{name} must be a segjax.ScalingConstants{hint}; got "
                         f"{type(constants).__name__} {constants!r}")
    for field, value in zip(CONSTANT_NAMES, constants, strict=True):
        check_range(f"{name}.{field}", value,
                    low=0.0 if field in positive else None)
    return constants

