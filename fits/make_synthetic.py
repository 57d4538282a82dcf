"""Make the synthetic observation sets of ``fits/data/synthetic`` (fixed seed, reproducible).

Every set is the model at the paper's constants (C_S, C_δ, β_δ, C_D, β_D) = (0.26, 4.10, 0.35,
0.055, 1.42) on the fine grid ``Grid.accurate()`` plus Gaussian noise of the stated σ:

- deposits c_s(x/L) at the conditions of Figs. 3 and 7, 25 points, σ = 0.02;
- I_d against v_r (mm/s) at L = 0.5 m for two Fig. 8 mixtures, and against ṁ (g/s) in the
  Fig. 2 bin (ρ = 2500 kg/m³, f = 0.6, T = 9 mm, W = 0.44 m, α = 24°), σ = 0.02;
- δ against q for three Fig. 6 mixtures, σ = 5 %; D against q for the same, σ = 10 %.

Usage: ``python fits/make_synthetic.py [--overwrite]`` (refuses to replace existing files).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import segjax
from segjax.fitting import synthetic_set, write_observation_set

SEED = 2015
OUT = Path(__file__).resolve().parent / "data" / "synthetic"
MM = 1e-3

DEPOSITS = {  # name: (d_s, d_l, q, L), SI
    "fig7a_deposit_1_1.5mm": (1.0 * MM, 1.5 * MM, 1.2e-3, 0.50),
    "fig7b_deposit_1_2mm": (1.0 * MM, 2.0 * MM, 8.2e-4, 0.50),
    "fig3_deposit_1.75_3mm": (1.75 * MM, 3.0 * MM, 4.20e-3, 0.40),
    "fig3_deposit_3_4mm": (3.0 * MM, 4.0 * MM, 3.30e-3, 0.40),
}
RISE_SWEEPS = {  # name: (d_s, d_l), L = 0.5 m, v_r in m/s
    "fig8_intensity_1_3mm": (1.0 * MM, 3.0 * MM),
    "fig8_intensity_1_1.5mm": (1.0 * MM, 1.5 * MM),
}
RISE_VELOCITIES = np.geomspace(0.5e-3, 20e-3, 6)
FEED_RATES = np.geomspace(5e-3, 60e-3, 5)  # ṁ, kg/s
FIG6_MIXTURES = {"2_4mm": (2.0 * MM, 4.0 * MM), "1_3mm": (1.0 * MM, 3.0 * MM),
                 "0.5_1mm": (0.5 * MM, 1.0 * MM)}
FLOW_RATES = np.geomspace(3e-4, 8e-3, 6)  # q, m²/s


def observation_sets():
    """The synthetic sets, generated in a fixed order from one seeded generator."""
    rng = np.random.default_rng(SEED)
    grid = segjax.Grid.accurate()
    source = "synthetic: segjax model at the paper's constants + Gaussian noise (make_synthetic.py)"
    made = []
    for name, (d_s, d_l, q, L) in DEPOSITS.items():
        made.append(synthetic_set(name, "deposit", {"d_s": d_s, "d_l": d_l, "q": q, "L": L},
                                  x=np.linspace(0.02, 0.98, 25), uncertainty=0.02, rng=rng,
                                  grid=grid, source=source))
    for name, (d_s, d_l) in RISE_SWEEPS.items():
        made.append(synthetic_set(name, "intensity", {"d_s": d_s, "d_l": d_l, "L": 0.5,
                                                      "alpha_deg": 24.0},
                                  sweep="v_r", x=RISE_VELOCITIES, uncertainty=0.02, rng=rng,
                                  grid=grid, source=source))
    made.append(synthetic_set("fig2_intensity_feed_1_2mm", "intensity",
                              {"d_s": 1.0 * MM, "d_l": 2.0 * MM, "L": 0.5, "rho": 2500.0,
                               "f": 0.6, "T": 9e-3, "W": 0.44, "alpha_deg": 24.0},
                              sweep="m_dot", x=FEED_RATES, uncertainty=0.02, rng=rng, grid=grid,
                              source=source))
    for kind, sigma in (("delta", "5%"), ("D", "10%")):
        for label, (d_s, d_l) in FIG6_MIXTURES.items():
            made.append(synthetic_set(f"fig6_{kind}_{label}", kind, {"d_s": d_s, "d_l": d_l},
                                      sweep="q", x=FLOW_RATES, uncertainty=sigma, rng=rng,
                                      grid=grid, source=source))
    return made


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overwrite", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    generator = {"script": "fits/make_synthetic.py", "seed": SEED,
                 "constants": dict(zip(segjax.CONSTANT_NAMES, segjax.PAPER_CONSTANTS,
                                       strict=True)),
                 "grid": "Grid.accurate()", "segjax": segjax.__version__}
    sets = observation_sets()
    targets = [OUT / f"{s.name}{ext}" for s in sets for ext in (".csv", ".json")]
    existing = [p for p in targets if p.exists()]
    if existing and not args.overwrite:
        print(f"{existing[0]} exists; pass --overwrite to replace the synthetic sets",
              file=sys.stderr)
        return 1
    for s in sets:
        csv_path, json_path = write_observation_set(s, OUT, overwrite=args.overwrite,
                                                    generator=generator)
        print(f"wrote {json_path.relative_to(OUT.parent.parent)} ({s.num_points} points)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
