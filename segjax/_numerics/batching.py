"""``jax.vmap`` of a column solver folded into its own batch axis.

The march is written for a batch of columns laid out (N_z + 1, B), the batch last. Under a
user's ``jax.vmap`` (of ``segjax.intensity``, say) every array gains a leading axis of size
N; left to ``vmap``, each ``lax.cond`` of the safeguard (whose predicate then differs
between the mapped cases) becomes a ``select`` that runs the backward-Euler retry at every
step for every column. :func:`fold_vmap` instead moves the mapped axis into the batch axis,
(N, …, B) → (…, N·B), calls the solver once on the wider batch, and unfolds the result: the
mapped computation is the batched one, conds included.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _fold(x, batched, axis_size):
    """(N, …, B) → (…, N·B); an unmapped x (…, B) is broadcast over N first."""
    if not batched:
        x = jnp.broadcast_to(x, (axis_size,) + jnp.shape(x))
    x = jnp.moveaxis(x, 0, -2)
    return x.reshape(x.shape[:-2] + (-1,))


def _unfold(x, axis_size):
    """(…, N·B) → (N, …, B)."""
    x = x.reshape(x.shape[:-1] + (axis_size, -1))
    return jnp.moveaxis(x, -2, 0)


def fold_vmap(solve, is_column):
    """``solve(*args) -> outputs`` with a ``vmap`` rule that folds the mapped axis into the
    trailing batch axis.

    Args:
        solve: a function of arrays whose column arguments end in the batch axis B and whose
            outputs all do.
        is_column: ``args -> pytree of bools`` (the structure of ``args``), True for the
            leaves that carry the batch axis. A mapped leaf that does not (a station, a
            step length) cannot be folded: then the plain ``vmap`` of ``solve`` is used.

    ``is_column`` is asked of the unmapped arguments, whose shapes are those ``solve`` is
    written for (inside the rule the mapped axis is in front, and per-heap stations of shape
    (1, B) would not be recognised). The rule sees the arguments' leaves only (``None``
    fields of a pytree are not passed): JAX's forward-mode rule of a custom ``vmap`` compares
    the argument tree with and without ``None`` leaves, and fails on moving nodes' arguments
    otherwise. Forward mode reaches the
    rule through ``jax.hessian`` (``jacfwd`` of ``jacrev``): after reverse mode's partial
    evaluation JAX no longer applies a custom derivative, so the outer ``jacfwd``
    differentiates the solver itself.
    """

    def call(*args):
        flat, tree = jax.tree_util.tree_flatten(args)
        columns = jax.tree_util.tree_leaves(is_column(args))

        def solve_leaves(*leaves):
            return solve(*jax.tree_util.tree_unflatten(tree, leaves))

        folded = jax.custom_batching.custom_vmap(solve_leaves)

        @folded.def_vmap
        def _rule(axis_size, mapped, *flat):
            if not any(mapped):
                # Nothing mapped (JAX calls the rule so under jax.hessian, where only the
                # tangents are mapped): the outputs are not mapped either. Marked mapped,
                # they were mapped a second time: a TypeError from inside JAX.
                out = solve_leaves(*flat)
                return out, jax.tree_util.tree_map(lambda _: False, out)
            if any(m and not c for m, c in zip(mapped, columns, strict=True)):
                in_axes = [0 if m else None for m in mapped]
                out = jax.vmap(solve_leaves, in_axes=tuple(in_axes))(*flat)
                return out, jax.tree_util.tree_map(lambda _: True, out)
            flat = [_fold(x, m, axis_size) if c else x for x, m, c in
                    zip(flat, mapped, columns, strict=True)]
            out = jax.tree_util.tree_map(lambda x: _unfold(x, axis_size), solve_leaves(*flat))
            return out, jax.tree_util.tree_map(lambda _: True, out)

        return folded(*flat)

    return call


@jax.custom_batching.custom_vmap
def all_of_batch(mask):
    """``jnp.all(mask)``, and under ``jax.vmap`` the same over every mapped case: one
    unmapped bool, so that a ``lax.cond`` on it stays a cond (on a mapped predicate ``vmap``
    makes it a ``select`` that runs both branches)."""
    return jnp.all(mask)


@all_of_batch.def_vmap
def _all_of_batch_rule(axis_size, in_batched, mask):
    return jnp.all(mask), False
