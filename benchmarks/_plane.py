"""The (Λ, Pe) plane of the accuracy benchmarks beyond the paper's band, in one place:
Λ ∈ [1e-2, 1e2] × Pe ∈ [1, 1e3], ``size`` log-spaced values per axis (``plane.py`` stores its
converged reference; ``refined_deposit.py``, ``status_deposit.py`` and
``status_derivatives.py`` sample the same points), and the wider range of the robustness
checks (``stability_atlas.py``, ``grid_robustness.py``)."""

from __future__ import annotations

import argparse

import numpy as np
from _output import add_out_options, refuse_existing_out

LAM_RANGE = (1e-2, 1e2)
PE_RANGE = (1.0, 1e3)
ATLAS_LAM_RANGE = (1e-4, 1e3)
ATLAS_PE_RANGE = (1e-2, 1e5)


def plane(size, lam_range=LAM_RANGE, pe_range=PE_RANGE):
    """The plane's points (Λ, Pe), flat, Λ varying slowest."""
    lam, pe = np.meshgrid(np.geomspace(*lam_range, size), np.geomspace(*pe_range, size),
                          indexing="ij")
    return lam.ravel(), pe.ravel()


def feed_option(parser):
    """``--c0``: the feed concentration of the small particles (0.5 unless given)."""
    parser.add_argument("--c0", type=float, default=0.5,
                        help="feed concentration of the small particles (0.5)")


def plane_arguments(doc: str, default_size: int, configure=None):
    """The command line of a plane benchmark: ``--size`` (points per axis), ``--out FILE
    [--overwrite]`` (refused before any work where FILE exists) and what ``configure(parser)``
    adds; returns (args, Λ, Pe) of the plane."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--size", type=int, default=default_size)
    if configure is not None:
        configure(parser)
    add_out_options(parser)
    args = parser.parse_args()
    refuse_existing_out(parser, args)
    return (args, *plane(args.size))
