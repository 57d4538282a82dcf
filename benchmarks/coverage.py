"""Simulation-based calibration of the posterior: do 50 % and 90 % credible intervals cover?

Each replicate draws "true" constants from the prior, makes synthetic data at them with fresh
Gaussian noise (2 deposit profiles of 15 points, σ = 0.02, and sweeps of δ, D and |S| over 5
flow rates, σ = 5 %, 10 %, 5 %), samples the posterior under that same prior and records, per
constant, whether the truth lies in the central 50 % and 90 % credible intervals and its rank
among the draws. If the likelihood, the prior and the sampler are right, each indicator is
Bernoulli(0.5) or Bernoulli(0.9) across replicates, so the coverage over N replicates lies in
the binomial band p ± 1.96 √(p(1 − p)/N) in 95 % of runs (per constant and level: with ten
such numbers, one outside its band is not alarming, several are).

To keep 50+ replicates affordable on a 2-core machine it is cheaper than a real analysis, and
says so: a coarse grid (16 × 8, no safeguard) for both the data and the likelihood (the model
is then exact for the data, and coverage tests the inference, not the discretisation), short
chains (4 × 100 draws after 100 warm-up steps), and a prior narrower than the library's
default (log-width 0.15 around the paper's constants; truths drawn from it stay in the
physical range where the coarse grid is well behaved). Every replicate uses the same shapes,
so the sampler compiles once.

Usage: ``python benchmarks/coverage.py [--replicates N] [--draws N] [--warmup N]
[--out FILE [--overwrite]]``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np
from _output import add_out_options, emit, refuse_existing_out

import segjax
from segjax import CONSTANT_NAMES, ScalingConstants
from segjax.fitting import synthetic_set
from segjax.fitting._posterior import sample_posterior
from segjax.fitting._priors import default_priors

GRID = segjax.Grid(num_x=16, num_z=8, safeguard=False, grading="quadratic")
PRIOR = default_priors(0.15)
DEPOSITS = [(1.0e-3, 1.5e-3, 1.2e-3, 0.5), (1.5e-3, 3.0e-3, 3.0e-3, 0.4)]  # d_s, d_l, q, L
FLOW_RATES = np.geomspace(4e-4, 6e-3, 5)
LEVELS = (0.5, 0.9)


def replicate_sets(truth: ScalingConstants, rng):
    """The synthetic observation sets of one replicate, at constants ``truth``."""
    sets = [synthetic_set(f"deposit{k}", "deposit", dict(zip(("d_s", "d_l", "q", "L"), c,
                                                             strict=True)),
                          x=np.linspace(0.03, 0.97, 15), uncertainty=0.02, constants=truth,
                          rng=rng, grid=GRID) for k, c in enumerate(DEPOSITS)]
    sets += [synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q", x=FLOW_RATES,
                           uncertainty=sigma, constants=truth, rng=rng, grid=GRID)
             for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "5%"))]
    return sets


def replicate(seed: int, *, draws: int = 100, warmup: int = 100, chains: int = 4):
    """One replicate: (covered (len(LEVELS), 5) booleans, rank of the truth in [0, 1] (5,),
    the posterior)."""
    rng = np.random.default_rng(seed)
    truth = ScalingConstants(*np.exp(PRIOR.mean_log + PRIOR.sd_log * rng.standard_normal(5)))
    sets = replicate_sets(truth, rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        post = sample_posterior(sets, priors=PRIOR, num_chains=chains, num_samples=draws,
                                num_warmup=warmup, grid=GRID, seed=seed, progress=False)
    truth = np.array(truth)
    covered = np.array([[low <= t <= high for t, (low, high) in zip(truth, post.interval(p),
                                                                     strict=True)]
                        for p in LEVELS])
    rank = np.mean(post.draws < truth[None, :], axis=0)
    return covered, rank, post


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=50)
    parser.add_argument("--draws", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=100)
    add_out_options(parser)
    args = parser.parse_args(argv)
    refuse_existing_out(parser, args)
    covered, ranks, failed = [], [], 0
    reasons = {"R-hat": 0, "ESS": 0, "divergent": 0}
    started = time.perf_counter()
    for seed in range(args.replicates):
        c, r, post = replicate(seed, draws=args.draws, warmup=args.warmup)
        covered.append(c)
        ranks.append(r)
        failed += not post.diagnostics.passed
        for reason in reasons:
            reasons[reason] += any(reason in p for p in post.diagnostics.problems)
        print(f"replicate {seed}: covered 50% {c[0].astype(int)}, 90% {c[1].astype(int)}, "
              f"diagnostics {'ok' if post.diagnostics.passed else 'FAILED'}", flush=True)
    seconds = time.perf_counter() - started
    covered, ranks = np.array(covered), np.array(ranks)
    n = covered.shape[0]
    lines = [f"Simulation-based calibration: {n} replicates, prior log-width "
             f"{PRIOR.sd_log[0]:g} around the paper's constants, grid {GRID.num_x}×{GRID.num_z}, "
             f"4 chains × {args.draws} draws after {args.warmup} warm-up; {seconds:.0f} s "
             f"wall ({seconds / n:.1f} s per replicate, 2-core machine shared with other work); "
             f"replicates whose sampler diagnostics failed: {failed} (R-hat > 1.01: "
             f"{reasons['R-hat']}, bulk ESS < 100 per chain: {reasons['ESS']}, any divergence: "
             f"{reasons['divergent']}).", "",
             "| constant | 50 % coverage | 95 % band | 90 % coverage | 95 % band | "
             "mean rank (0.5 ideal) |", "|---|---|---|---|---|---|"]
    outside = 0
    for k, name in enumerate(CONSTANT_NAMES):
        cells = []
        for j, p in enumerate(LEVELS):
            half = 1.96 * math.sqrt(p * (1 - p) / n)
            value = covered[:, j, k].mean()
            inside = abs(value - p) <= half
            outside += not inside
            cells += [f"{value:.2f}{'' if inside else ' (outside)'}",
                      f"[{p - half:.2f}, {p + half:.2f}]"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {ranks[:, k].mean():.3f} |")
    lines += ["", f"{outside} of {2 * len(CONSTANT_NAMES)} coverages outside their 95 % "
              "binomial band (about 0.5 expected by chance)."]
    emit("\n".join(lines) + "\n", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
