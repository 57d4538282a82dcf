"""Run times of several variants taken side by side: in rounds, each round calling every
variant once, the minimum over the rounds kept. On a shared machine whose speed drifts over
minutes, timing one variant after another puts the drift between them; rounds spread it over
all of them alike."""

from __future__ import annotations

import time

import jax


def interleaved_minimum(calls, rounds: int = 5) -> dict:
    """label → least seconds of one call, over ``rounds`` rounds of every call in ``calls``
    (label → a function of no arguments, already compiled: call it once before)."""
    best = {label: float("inf") for label in calls}
    for _ in range(rounds):
        for label, call in calls.items():
            start = time.perf_counter()
            jax.block_until_ready(call())
            best[label] = min(best[label], time.perf_counter() - start)
    return best


def least_time(call, repeats: int = 5) -> float:
    """The least seconds of one call of ``call`` (a function of no arguments) over ``repeats``
    calls, after one call that compiles it."""
    jax.block_until_ready(call())
    return interleaved_minimum({"call": call}, rounds=repeats)["call"]
