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
    """

    @jax.custom_batching.custom_vmap
    def folded(*args):
        return solve(*args)

    @folded.def_vmap
    def _rule(axis_size, in_batched, *args):
        columns = jax.tree_util.tree_leaves(is_column(args))
        mapped = jax.tree_util.tree_leaves(in_batched)
        if any(m and not c for m, c in zip(mapped, columns, strict=True)):
            in_axes = jax.tree_util.tree_map(lambda m: 0 if m else None, list(in_batched))
            out = jax.vmap(solve, in_axes=tuple(in_axes))(*args)
            return out, jax.tree_util.tree_map(lambda _: True, out)
        flat, tree = jax.tree_util.tree_flatten(args)
        flat = [_fold(x, m, axis_size) if c else x for x, m, c in
                zip(flat, mapped, columns, strict=True)]
        out = solve(*jax.tree_util.tree_unflatten(tree, flat))
        out = jax.tree_util.tree_map(lambda x: _unfold(x, axis_size), out)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return folded
