"""Derivatives of the march: implicit (default) against unrolled and against central
differences, jax.vmap against the batched call, and the reverse-mode storage per x step."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src.ad_checkpoint import saved_residuals

import segjax
from segjax._stations import prepass_grids

IMPLICIT = segjax.Grid(num_x=48, num_z=24)
UNROLLED = dataclasses.replace(IMPLICIT, adjoint="unrolled")
SMOOTH = [(0.83, 19.4, 0.5), (3.0, 20.0, 0.3)]
STIFF = [(3.0, 50.0, 0.4), (30.0, 1000.0, 0.5)]  # both need backward-Euler fallback steps


def _intensity(x, grid):
    """I_d of the cases in the rows of x = (Λ, Pe, c0)."""
    return segjax.intensity(x[..., 0], x[..., 1], c0=x[..., 2], grid=grid, warn=False)


def _central_jacobian(function, x, relative_step=1e-5):
    """∂f/∂x by central differences with steps h_i = relative_step · |x_i|."""
    x = np.asarray(x, dtype=float)
    columns = []
    for i in np.ndindex(x.shape):
        step = np.zeros_like(x)
        step[i] = relative_step * abs(x[i])
        columns.append((function(x + step) - function(x - step)) / (2 * step[i]))
    return np.stack([np.asarray(c) for c in columns], axis=-1).reshape(
        np.shape(columns[0]) + x.shape)


def _assert_close(derivative, reference, rtol):
    scale = np.max(np.abs(reference))
    np.testing.assert_allclose(derivative, reference, rtol=0, atol=rtol * scale)


def test_stiff_cases_use_the_safeguard():
    _, status = segjax.intensity(*np.array(STIFF).T[:2], c0=np.array(STIFF)[:, 2],
                                 grid=IMPLICIT, warn=False, return_status=True)
    assert np.all(np.asarray(status.fallback_steps) > 0)


@pytest.mark.parametrize("case", SMOOTH + STIFF)
def test_grad_single_matches_central_differences(case):
    x = jnp.asarray(case)
    implicit = np.asarray(jax.grad(_intensity)(x, IMPLICIT))
    _assert_close(implicit, _central_jacobian(lambda y: _intensity(y, IMPLICIT), case), 1e-6)


@pytest.mark.parametrize("case", [(0.83, 19.4, 0.5), (0.3, 10.0, 0.7)])
def test_grad_unrolled_without_safeguard_matches_implicit(case):
    """Differentiating through the Newton iterations (no safeguard: its retry makes the
    unrolled program compile for ≈ 20–25 s; through it: the slow test below) gives the
    converged root's derivative to ~ the Newton residual, where every step converges."""
    _, status = segjax.intensity(*case[:2], c0=case[2], grid=IMPLICIT, warn=False,
                                 return_status=True)
    assert int(status.fallback_steps) == 0 and bool(status.converged)
    x = jnp.asarray(case)
    implicit = np.asarray(jax.grad(_intensity)(
        x, dataclasses.replace(IMPLICIT, safeguard=False)))
    unrolled = np.asarray(jax.grad(_intensity)(
        x, dataclasses.replace(UNROLLED, safeguard=False)))
    _assert_close(implicit, unrolled, 1e-8)


@pytest.mark.slow  # ≈ 25–40 s: the unrolled program through the safeguard compiles slowly
@pytest.mark.parametrize("case", SMOOTH + STIFF)
def test_grad_unrolled_through_the_safeguard_matches_implicit(case):
    x = jnp.asarray(case)
    implicit = np.asarray(jax.grad(_intensity)(x, IMPLICIT))
    unrolled = np.asarray(jax.grad(_intensity)(x, UNROLLED))
    # Unrolled Newton differs from the converged root's derivative by ~ the Newton residual.
    _assert_close(implicit, unrolled, 1e-8)


@pytest.mark.slow  # ≈ 30 s: the unrolled program with both continuation levels compiles slowly
def test_grad_unrolled_through_the_continuation_matches_implicit():
    """At (Λ, Pe) = (30, 100) and (79, 100) on 24 × 96 backward-Euler retries are solved by
    continuation in the step length (without it Newton does not converge); differentiating
    through its stages (rematerialised in the backward pass) gives the implicit derivative
    of the root they end on."""
    grid = segjax.Grid(num_x=24, num_z=96)
    x = jnp.asarray([[30.0, 100.0, 0.5], [79.0, 100.0, 0.5]])
    implicit = np.asarray(jax.jacrev(_intensity)(x, grid))
    unrolled = np.asarray(jax.jacrev(_intensity)(x, dataclasses.replace(grid,
                                                                        adjoint="unrolled")))
    assert np.all(np.abs(implicit[:, :, 0]).sum(axis=1) > 1e-5)  # ∂/∂Λ is felt
    _assert_close(implicit, unrolled, 1e-8)


@pytest.mark.slow  # 23 s; test_solver's batched gradient and the single case here stay
def test_batched_grad_jacfwd_jvp_match_central_differences():
    x = jnp.asarray(SMOOTH + STIFF)
    reference = _central_jacobian(lambda y: _intensity(y, IMPLICIT), x)  # (4, 4, 3)
    per_case = np.einsum("iij->ij", reference)  # each I_d depends on its own row only
    grad = np.asarray(jax.grad(lambda y: jnp.sum(_intensity(y, IMPLICIT)))(x))
    jacobian = np.asarray(jax.jacfwd(_intensity)(x, IMPLICIT))
    direction = jnp.asarray(np.random.default_rng(0).normal(size=x.shape)) * x
    _, tangent = jax.jvp(lambda y: _intensity(y, IMPLICIT), (x,), (direction,))
    for i in range(x.shape[0]):
        _assert_close(grad[i], per_case[i], 1e-6)
        _assert_close(jacobian[i], reference[i], 1e-6)
        _assert_close(np.asarray(tangent)[i], per_case[i] @ np.asarray(direction)[i], 1e-6)
    unrolled = np.asarray(jax.jacfwd(_intensity)(x, UNROLLED))
    _assert_close(jacobian, unrolled, 1e-8)


def test_deposit_jacobian_in_the_constants_matches_central_differences():
    heaps = (jnp.asarray([1e-3, 1e-3]), jnp.asarray([2e-3, 3e-3]), jnp.asarray([2e-3, 6e-3]),
             jnp.asarray([0.5, 0.8]))

    def deposit(a):
        lam, pe = segjax.dimensionless(*heaps, segjax.ScalingConstants.from_array(a))
        return segjax.solve(lam, pe, grid=IMPLICIT, warn=False).deposit

    a = np.array(segjax.PAPER_CONSTANTS)
    jacobian = np.asarray(jax.jacfwd(deposit)(jnp.asarray(a)))
    _assert_close(jacobian, _central_jacobian(deposit, a), 1e-6)
    reverse = np.asarray(jax.jacrev(deposit)(jnp.asarray(a)))
    _assert_close(reverse, jacobian, 1e-12)


FRONT_INTERFACE = segjax.Grid(num_x=24, num_z=12, grading="front", z_grading="interface")


def _check_second_derivatives(x, grid, hessian):
    """``jax.hessian`` (``jacfwd`` of ``jacrev``) and a ``vmap`` of Hessian-vector products
    (``jvp`` of ``grad``) against the Hessian ``hessian`` of ``jacfwd`` of ``jacfwd``."""
    _assert_close(np.asarray(jax.hessian(_intensity)(x, grid)), hessian, 1e-10)
    gradient = jax.grad(lambda y: _intensity(y, grid))
    directions = jnp.asarray([[1.0, 0.0, 0.0], [0.3, -1.0, 0.2]]) * x[None, :]
    products = jax.vmap(lambda d: jax.jvp(gradient, (x,), (d,))[1])(directions)
    _assert_close(np.asarray(products), np.asarray(directions) @ hessian.T, 1e-10)


@pytest.mark.parametrize("grid", [
    IMPLICIT,
    pytest.param(segjax.Grid(num_x=24, num_z=12, flux="fitted", scheme="tr_bdf2"),
                 marks=pytest.mark.slow),  # 117 s with two workers
], ids=["capped", "fitted"])
def test_second_derivatives_forward_over_forward_match_central_differences(grid):
    """The implicit rule applied twice: the Hessian of I_d in (Λ, Pe, c0) by ``jacfwd`` of
    ``jacfwd`` equals central differences of ``jax.grad`` (the same discrete solution's
    derivative), at a smooth heap and at one whose steps fall back to backward Euler; it is
    symmetric; and forward over reverse (``jax.hessian``, a ``vmap`` of Hessian-vector
    products: a ``TypeError`` from inside JAX before the folded ``vmap`` passed an unmapped
    call on as unmapped) gives it too. (The cases in one test: one process compiles once.)"""
    gradient = jax.grad(_intensity)
    for case in (SMOOTH[0], STIFF[0]):
        x = jnp.asarray(case)
        hessian = np.asarray(jax.jacfwd(jax.jacfwd(_intensity))(x, grid))
        central = _central_jacobian(lambda y: np.asarray(gradient(jnp.asarray(y), grid)),
                                    case, relative_step=1e-4)
        _assert_close(hessian, central, 1e-5)
        _assert_close(hessian, hessian.T, 1e-10)
        _check_second_derivatives(x, grid, hessian)


@pytest.mark.slow  # 64 s with two workers
def test_forward_over_reverse_on_moving_nodes():
    """``jax.hessian`` on front stations with moving z nodes, whose arguments carry ``None``
    fields through the folded ``vmap`` (an ``AssertionError`` from inside JAX before its
    rule saw the leaves only)."""
    for case in (SMOOTH[0], STIFF[0]):
        x = jnp.asarray(case)
        hessian = np.asarray(jax.jacfwd(jax.jacfwd(_intensity))(x, FRONT_INTERFACE))
        _check_second_derivatives(x, FRONT_INTERFACE, hessian)


MAPPED = jnp.asarray(SMOOTH + STIFF + [(0.1, 5.0, 0.7), (10.0, 300.0, 0.5)])


@pytest.mark.slow  # 9 s; vmap = batch stays checked in tests/test_stations.py
def test_vmap_equals_batched_call():
    x = MAPPED
    batched = _intensity(x, IMPLICIT)
    mapped = jax.vmap(lambda y: _intensity(y, IMPLICIT))(x)
    np.testing.assert_allclose(mapped, batched, rtol=0, atol=1e-13)
    deposit = segjax.solve(x[:, 0], x[:, 1], c0=x[:, 2], grid=IMPLICIT, warn=False).deposit
    mapped_deposit = jax.vmap(lambda y: segjax.solve(y[0], y[1], c0=y[2], grid=IMPLICIT,
                                                     warn=False).deposit)(x)
    np.testing.assert_allclose(mapped_deposit, deposit, rtol=0, atol=1e-13)


@pytest.mark.slow
def test_vmap_of_batched_calls_and_of_gradients():
    x = MAPPED
    batched = _intensity(x, IMPLICIT)
    # vmap of a batched call (mapped axis folded in front of the batch) and of grad.
    nested = jax.vmap(lambda y: _intensity(y, IMPLICIT))(x.reshape(3, 2, 3))
    np.testing.assert_allclose(nested.ravel(), batched, rtol=0, atol=1e-13)
    grad = jax.grad(lambda y: jnp.sum(_intensity(y, IMPLICIT)))(x)
    np.testing.assert_allclose(jax.vmap(jax.grad(lambda y: _intensity(y, IMPLICIT)))(x), grad,
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        jax.grad(lambda y: jnp.sum(jax.vmap(lambda z: _intensity(z, IMPLICIT))(y)))(x), grad,
        rtol=1e-12, atol=1e-15)


def _columns_stored_per_step(grid, batch):
    """Bytes that reverse mode stores for the backward pass ÷ (bytes of one column array of
    the batch × num_x); traced only, never compiled."""
    lam = jnp.linspace(0.5, 20.0, batch)

    def loss(lam):
        return jnp.sum(segjax.intensity(lam, 10 * lam, grid=grid, warn=False) ** 2)

    stored = sum(int(np.prod(aval.shape)) * aval.dtype.itemsize
                 for aval, _ in saved_residuals(loss, lam))
    return stored / (grid.num_x * (grid.num_z + 1) * batch * 8)


@pytest.mark.parametrize("batch", [1, 32])
def test_reverse_mode_stores_at_most_30_column_arrays_per_step(batch):
    implicit = _columns_stored_per_step(IMPLICIT, batch)
    unrolled = _columns_stored_per_step(UNROLLED, batch)
    assert implicit <= 30, implicit
    assert unrolled > 3 * implicit, (unrolled, implicit)  # what the implicit rule removed
    # The continuation levels are rematerialised under the unrolled adjoint: without that,
    # reverse mode kept every stage's Newton residuals of both levels at every step (≈ 15500
    # column arrays per step here, 36 GB at B = 64 on the default grid), taken or not.
    assert unrolled <= 400, unrolled


def _count_primitive(jaxpr, name):
    """How often the primitive ``name`` occurs in a jaxpr, sub-jaxprs included."""
    count = 0
    for eqn in jaxpr.eqns:
        count += eqn.primitive.name == name
        for value in eqn.params.values():
            for item in value if isinstance(value, (tuple, list)) else (value,):
                inner = getattr(item, "jaxpr", item)
                if hasattr(inner, "eqns"):
                    count += _count_primitive(inner, name)
    return count


def test_backward_pass_does_not_rerun_the_forward_solve():
    """grad's backward pass rebuilds each step's linearisation from the saved column and θ;
    the forward solve (Newton and safeguard, one ``custom_vmap_call``) appears once in the
    whole program, in the forward scan, not again in the rematerialised backward scan. (With
    stations that follow the front, the two pre-passes that place them outside the table of
    ``segjax._front_table`` are two more marches, one forward solve each, none in the backward
    pass; and the predicate that decides whether they run, over the whole batch, is one more
    ``custom_vmap_call``.)"""
    lam = jnp.linspace(0.5, 3.0, 4)

    def loss(lam):
        return jnp.sum(segjax.intensity(lam, 10 * lam, grid=IMPLICIT, warn=False) ** 2)

    forward = _count_primitive(jax.make_jaxpr(loss)(lam).jaxpr, "custom_vmap_call")
    gradient = _count_primitive(jax.make_jaxpr(jax.grad(loss))(lam).jaxpr, "custom_vmap_call")
    assert forward == 1 and gradient == 1, (forward, gradient)
    front = dataclasses.replace(IMPLICIT, grading="front")

    def loss_front(lam):
        return jnp.sum(segjax.intensity(lam, 10 * lam, grid=front, warn=False) ** 2)

    forward = _count_primitive(jax.make_jaxpr(loss_front)(lam).jaxpr, "custom_vmap_call")
    gradient = _count_primitive(jax.make_jaxpr(jax.grad(loss_front))(lam).jaxpr,
                                "custom_vmap_call")
    calls = 1 + len(prepass_grids()) + 1
    assert forward == calls and gradient == calls, (forward, gradient)
