"""The numerical method: finite volumes in z, an implicit θ-march in x, Newton per column.

Equation (dimensionless, small particles, c = c_s):

    ∂x(u c) + ∂z F = 0,    F = w c − Λ h c (1 − c) − (1/Pe) ∂z c

with c(0, z) = c0, zero segregation + diffusion flux at z = 0 and z = −1, and the advective
outflow w c through z = −1 (the deposit). A negative Λ gives the large-particle equation.

Unknown. The departure v = c − c0. Continuity is exact on the grid (see ``segjax._flow``), so
the c0 part of the advective flux cancels identically and never enters the arithmetic: small
departures (Λ → 0) keep their relative precision, also in float32.

The modules, in the order the data flows:

- ``column``: the leaves of a solve (Λ, 1/Pe, c0) and the z-grid arrays;
- ``flux``: the capped face flux F_f, its derivatives, and the net flux G of each cell;
- ``fitted_flux``: the exact two-point (Riccati-fitted) face relation R(F, v_l, v_r) = 0;
- ``step``: the residual R(v'; v, p) = 0 that one x step solves, with ∂R/∂v' tridiagonal;
- ``tridiagonal``: direct solves (cyclic reduction for batches, LAPACK for single columns);
- ``newton``: a fixed number of Newton iterations on a residual with tridiagonal Jacobian;
- ``march``: the ``lax.scan`` over x with the backward-Euler safeguard and the status;
- ``fitted_march``: the march with the fitted flux (node values and face fluxes as
  unknowns), TR-BDF2 or θ-stages, and the same safeguard.
- ``adjoint``: exact derivatives of a step as the root of its residual (implicit function
  theorem), whatever solver found it;
- ``batching``: a ``vmap`` rule that folds a mapped axis into the batch of columns.

``segjax._solve`` is the only importer of this package.
"""

from .column import Column, Physics
from .fitted_march import march as fitted_march
from .flux import cell_peclet, face_flux
from .march import MarchStatus, march

__all__ = ["Column", "MarchStatus", "Physics", "cell_peclet", "face_flux", "fitted_march", "march"]
