"""Make the library's table of I_d, ``segjax/data/intensity_table.npz``
(:func:`segjax.tabulated_intensity`).

The nodes are ``Grid.stiff()`` solves extrapolated against their half grid
(``richardson=True``) on a lattice of 1/16 decade in Λ, 1/8 decade in Pe (each the plane
widened by two spacings of its axis on each side: 69 × 29 nodes) at 25 feeds uniform in logit
c0 = ln(c0 / (1 − c0)) over [0.1, 0.9] (0.5 among them). Λ is the finer axis because where
the rising species is a minority (c0 ≳ 0.6) I_d turns sharply towards 1 at Λ ≈ 1–3 and high
Pe, and a spline at 1/8 decade in Λ rings there (up to 2.9e-3 at (Λ, Pe, c0) ≈ (2.05, 861,
0.75); at 1/16 decade 2.2e-4). I_d bends fastest in c0 towards either end, and there the feed
nodes are closest (0.019 apart at 0.1, 0.046 at 0.5): at seven (Λ, Pe) of the plane, 25 such
feeds put a cubic spline within 1.4e-4 of direct solves at 40 random feeds, 25 uniform ones
within 8.2e-4, nine uniform ones (0.1 apart) within 1.1e-2 (``feed_nodes.py``).

Each feed's lattice is two stored tables: the 1/8-decade table of ``table_route.py``
(``results/table_route_0.125.npz`` at c0 = 0.5, else ``results/feed_tables/c0_<c0>.npz``),
whose Λ nodes are every other node of the finer axis, and the Λ midpoints between them
(``results/feed_tables/c0_<c0>_midpoints.npz``). Both are reused where present, else solved
(≈ 35–110 s each on the 2-core CPU, depending on its load; ``--part I/N`` solves every N-th
missing one from the I-th, for N processes at once, and writes nothing else). Every one must
carry the current solver fingerprint: a table solved by another state of the solver is
refused, not mixed in. The file is not replaced without ``--overwrite``.

    python benchmarks/make_table.py [--overwrite]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _fingerprint import solver_fingerprint
from table_route import C0, RESULTS, build_table, solve_lattice

SPACING = 0.125
FEED_COUNT = 25
TARGET = Path(__file__).resolve().parents[1] / "segjax" / "data" / "intensity_table.npz"
FEED_TABLES = RESULTS / "feed_tables"


def feed_nodes():
    """The feeds: ``FEED_COUNT`` values uniform in logit c0 over [0.1, 0.9]."""
    logit = np.linspace(-np.log(9.0), np.log(9.0), FEED_COUNT)
    feeds = 1.0 / (1.0 + np.exp(-logit))
    feeds[[0, FEED_COUNT // 2, -1]] = (0.1, C0, 0.9)  # exactly
    return feeds


def table_path(c0, part="coarse"):
    """Where the feed's stored table is: ``part`` "coarse" (the 1/8-decade lattice) or
    "midpoints" (its Λ midpoints)."""
    if part == "midpoints":
        return FEED_TABLES / f"c0_{c0:.6f}_midpoints.npz"
    if c0 == C0:
        return RESULTS / f"table_route_{SPACING:g}.npz"
    return FEED_TABLES / f"c0_{c0:.6f}.npz"


def coarse_table(c0):
    """The 1/8-decade (Λ, Pe) table at ``c0``, from its file or solved now (and stored)."""
    path = table_path(c0)
    if path.exists():
        return np.load(path)
    path.parent.mkdir(exist_ok=True)
    return build_table(SPACING, path, c0=c0)


def midpoint_axis(coarse_log_lam):
    """The Λ midpoints between the coarse nodes that lie on the finer axis (the coarse axis
    reaches two coarse spacings beyond the plane, the finer one two fine spacings)."""
    return coarse_log_lam[1:-2] + SPACING / 2


def midpoint_table(c0):
    """I_d at the Λ midpoints (all the coarse table's Pe), from its file or solved now."""
    path = table_path(c0, "midpoints")
    if path.exists():
        return np.load(path)
    path.parent.mkdir(exist_ok=True)
    coarse = coarse_table(c0)
    return solve_lattice(midpoint_axis(coarse["log_lam"]), coarse["log_pe"], path, c0=c0)


def feed_table(c0):
    """The feed's table on the finer lattice: the coarse nodes within it interleaved in Λ with
    the midpoints. Returns (log_lam, log_pe, intensity, seconds, fingerprints)."""
    coarse, middle = coarse_table(c0), midpoint_table(c0)
    inner = slice(1, -1)
    if not np.allclose(middle["log_lam"], midpoint_axis(coarse["log_lam"]), rtol=0, atol=1e-12):
        raise SystemExit(f"c0 = {c0:g}: the midpoints' Λ axis is not the coarse table's")
    log_lam = np.empty(2 * middle["log_lam"].size + 1)
    log_lam[0::2], log_lam[1::2] = coarse["log_lam"][inner], middle["log_lam"]
    intensity = np.empty((log_lam.size, coarse["log_pe"].size))
    intensity[0::2], intensity[1::2] = coarse["intensity"][inner], middle["intensity"]
    seconds = float(coarse["seconds"]) + float(middle["seconds"])
    return (log_lam, np.asarray(coarse["log_pe"]), intensity, seconds,
            {str(coarse["fingerprint"]), str(middle["fingerprint"])})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overwrite", action="store_true", help=f"replace {TARGET.name}")
    parser.add_argument("--part", help="I/N: solve every N-th missing feed table from the I-th "
                                       "(I = 0 … N − 1) and stop")
    args = parser.parse_args()
    feeds = feed_nodes()
    if args.part is not None:
        try:
            index, count = (int(k) for k in args.part.split("/"))
            assert 0 <= index < count
        except (ValueError, AssertionError):
            parser.error(f"--part must be I/N with 0 <= I < N; got {args.part!r}")
        missing = [c0 for c0 in feeds if not table_path(c0, "midpoints").exists()]
        for c0 in missing[index::count]:
            midpoint_table(c0)
        return
    if TARGET.exists() and not args.overwrite:
        parser.error(f"{TARGET} exists; pass --overwrite to replace it")
    tables = [feed_table(c0) for c0 in feeds]
    current = solver_fingerprint()
    stale = [f"c0 = {c0:g}: {', '.join(sorted(prints))}"
             for c0, (*_, prints) in zip(feeds, tables, strict=True) if prints != {current}]
    if stale:
        parser.error(f"tables solved by another solver state than {current} (remove them to "
                     f"solve again): {'; '.join(stale)}")
    log_lam, log_pe = tables[0][0], tables[0][1]
    for table in tables[1:]:
        if not (np.array_equal(table[0], log_lam) and np.array_equal(table[1], log_pe)):
            parser.error("the feeds' tables have different (Λ, Pe) lattices")
    intensity = np.stack([table[2] for table in tables], axis=-1)
    seconds = sum(table[3] for table in tables)
    TARGET.parent.mkdir(exist_ok=True)
    np.savez_compressed(TARGET, log_lam=log_lam, log_pe=log_pe, c0=feeds, intensity=intensity,
                        fingerprint=current, seconds=seconds)
    print(f"{TARGET}: {intensity.shape[0]} × {intensity.shape[1]} × {intensity.shape[2]} nodes "
          f"(log10 Λ, log10 Pe, c0), {seconds:.0f} s of solves, fingerprint {current}")


if __name__ == "__main__":
    main()
