"""A posterior beyond the paper's band: NUTS on the table (``sample_posterior(grid="table")``)
beside NUTS on the sampler's default grid, on the noisy data of ``fit_beyond_band.py``.

The synthetic material of ``fit_beyond_band.py`` (C_S = 1.0, C_D = 0.02; Λ·Pe ≈ 130–180, Pe
≈ 20–320), its I_d sweeps made on 4096 × 512 with noise of seed 0 and its δ, D, |S| values.
For each likelihood: wall seconds of the fit, the warm-up (compilation included) and the draws;
divergences and the largest R̂; and per constant the posterior median and central 90 %
interval, and whether the true value lies in it. The grid (48 × 24) is the sampler's default,
sized for the paper's band; here its I_d is off by more than the data's σ.

Then the calibration of the table's error bars: ``--seeds`` more noise draws (seeds 1 … N,
Gaussian noise of the sets' σ added to the noise-free values), each fitted on the table and
sampled (``--chains`` × ``--coverage-draws``); for each constant, the share of seeds whose
posterior 90 % interval holds the truth, beside the share for the delta method's 90 %
interval (the fit's log-space standard errors, θ ± 1.645 σ). Both should be near 90 %.

    python benchmarks/posterior_table.py [--seeds 20] [--out results/posterior_table.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import warnings

import numpy as np
from _output import add_out_options, emit, refuse_existing_out
from fit_beyond_band import TRUE, observation_sets

import segjax
from segjax.fitting import POSTERIOR_GRID, PosteriorWarning, sample_posterior


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chains", type=int, default=4)
    parser.add_argument("--draws", type=int, default=1000)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--seeds", type=int, default=20,
                        help="noise draws for the coverage of the 90 %% intervals")
    parser.add_argument("--coverage-draws", type=int, default=500)
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    sets, _ = observation_sets(0)
    rows = []
    for label, grid in (("the table (`grid=\"table\"`)", "table"),
                        (f"the default grid {POSTERIOR_GRID.num_x} × {POSTERIOR_GRID.num_z}",
                         None)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PosteriorWarning)
            posterior = sample_posterior(sets, grid=grid, num_chains=args.chains,
                                         num_samples=args.draws, num_warmup=args.warmup,
                                         progress=False)
        low, high = posterior.interval(0.9).T
        median = np.median(posterior.draws, axis=0)
        cells = []
        for k, name in enumerate(segjax.CONSTANT_NAMES):
            true = getattr(TRUE, name)
            inside = "yes" if low[k] <= true <= high[k] else "**no**"
            cells.append(f"{median[k]:.4g} [{low[k]:.4g}, {high[k]:.4g}] {inside}")
        d = posterior.diagnostics
        s = posterior.seconds
        warned = "; ".join(str(w.message).split(". ")[0] for w in caught
                           if issubclass(w.category, PosteriorWarning)) or "none"
        rows.append(f"| {label} | {s['fit']:.1f} | {s['warmup']:.1f} | {s['sampling']:.1f} | "
                    f"{d.divergences} | {np.nanmax(d.rhat):.3f} | " + " | ".join(cells)
                    + f" | {warned} |")
    clean, _ = observation_sets(None)
    log_truth = np.log(np.asarray(TRUE))
    posterior_hits, delta_hits, started = [], [], time.perf_counter()
    for seed in range(1, args.seeds + 1):
        rng = np.random.default_rng(seed)
        noisy = [dataclasses.replace(s, values=s.values + s.sigma * rng.normal(size=s.values.shape))
                 for s in clean]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            posterior = sample_posterior(noisy, grid="table", num_chains=args.chains,
                                         num_samples=args.coverage_draws,
                                         num_warmup=args.warmup, progress=False, seed=seed)
        low, high = posterior.interval(0.9).T
        posterior_hits.append((low <= np.asarray(TRUE)) & (np.asarray(TRUE) <= high))
        fit = posterior.fit
        half = 1.6448536269514722 * np.sqrt(np.diag(fit.covariance))
        delta_hits.append(np.abs(fit.theta - log_truth) <= half)
    coverage_seconds = time.perf_counter() - started
    coverage = [
        "", f"## Coverage of the 90 % intervals on the table, {args.seeds} noise draws", "",
        f"Seeds 1 … {args.seeds}; {args.chains} chains × {args.coverage_draws} draws after "
        f"{args.warmup} warm-up each; {coverage_seconds:.0f} s for all of them (fits "
        "included). Share of the seeds whose interval holds the truth:", "",
        "| interval | " + " | ".join(segjax.CONSTANT_NAMES) + " |", "|" + "---|" * 6,
        "| posterior 90 % | " + " | ".join(f"{100 * v:.0f} %" for v in
                                           np.mean(posterior_hits, axis=0)) + " |",
        "| delta method 90 % | " + " | ".join(f"{100 * v:.0f} %" for v in
                                              np.mean(delta_hits, axis=0)) + " |"]
    truth = ", ".join(f"{name} = {getattr(TRUE, name):g}" for name in segjax.CONSTANT_NAMES)
    header = [
        "# A posterior beyond the paper's band: the table against the sampler's grid", "",
        f"Data of `fit_beyond_band.py` (noise, seed 0); truth {truth}. NUTS, {args.chains} "
        f"chains × {args.draws} draws after {args.warmup} warm-up, default log-normal priors; "
        "wall seconds on this machine, one run each (the warm-up's include compilation). Each "
        "constant: median [90 % interval], and whether the truth lies in it.", "",
        "| likelihood | fit s | warm-up s | draws s | divergences | max R̂ | "
        + " | ".join(segjax.CONSTANT_NAMES) + " | warning |",
        "|" + "---|" * 12]
    emit("\n".join(header + rows + coverage) + "\n", args.out)


if __name__ == "__main__":
    main()
