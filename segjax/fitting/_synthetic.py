"""Synthetic observation sets: the model at chosen constants plus stated Gaussian noise.

    y_i = m_i(constants) + σ_i ε_i,   ε_i ~ N(0, 1) from a seeded generator,

with σ_i absolute or relative to m_i. Concentrations and I_d are clipped to [0, 1] (as
digitised data are), which biases points within ~σ of the bounds slightly. Used by the tests,
the benchmark and ``fits/make_synthetic.py``; every set made here is marked ``synthetic``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from .._atomic import Staged
from .._constants import PAPER_CONSTANTS, ScalingConstants
from .._grid import Grid
from .._validate import check_bool
from ._data import KINDS, ObservationSet, checked_set
from ._loss import build_problem, predictions
from ._units import KIND_DIMENSIONS, parse_uncertainty


def synthetic_set(name: str, kind: str, conditions: dict, *, uncertainty, x=None, sweep=None,
                  constants: ScalingConstants = PAPER_CONSTANTS, rng=None, grid: Grid | None = None,
                  species: str = "small", c0: float = 0.5, source: str = "") -> ObservationSet:
    """An observation set of ``kind`` made by the model at ``constants`` plus noise.

    Args:
        name: the set's name (the file stem when written).
        kind: ``"deposit"``, ``"intensity"``, ``"delta"``, ``"D"`` or ``"S"``.
        conditions: control parameters in SI units (α in degrees): d_s, d_l, L and one of
            q, v_r (with alpha_deg), m_dot (with rho, f, T, W, alpha_deg); the swept one may be
            left out.
        uncertainty: σ as stated in a sidecar: a number (absolute, SI) or ``"p%"``.
        x: deposit stations x/L, or the values of the swept parameter (SI); None for one
            scalar observation.
        sweep: the control parameter that ``x`` sweeps (scalar kinds).
        constants: the constants that generate the data.
        rng: a ``numpy.random.Generator`` (None: noise-free).
        grid: the discretisation for deposits and I_d (default ``Grid()``).
        species, c0: whose concentration a deposit gives, and the small-particle feed fraction.
        source: a note on the provenance.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    grid = Grid() if grid is None else grid
    absolute, relative = parse_uncertainty(uncertainty, KIND_DIMENSIONS[kind])
    x = None if x is None else np.asarray(x, float)
    size = 1 if x is None else x.size
    template = ObservationSet(name=name, kind=kind, conditions=dict(conditions), sweep=sweep,
                              x=x, values=np.full(size, 0.5), sigma=np.ones(size),
                              species=species, c0=c0, synthetic=True, source=source,
                              uncertainty=uncertainty)
    problem, _ = build_problem([template], grid)
    model = np.asarray(predictions(constants, problem, grid))
    sigma = np.maximum(absolute, relative * np.abs(model)) * np.ones_like(model)
    values = model if rng is None else model + sigma * rng.standard_normal(model.shape)
    if KIND_DIMENSIONS[kind] == "fraction":
        values = np.clip(values, 0.0, 1.0)
    else:
        values = np.abs(values)
    # The loader computes a relative σ from the observed values: store it the same way.
    sigma = np.maximum(absolute, relative * np.abs(values)) * np.ones_like(values)
    return dataclasses.replace(template, values=values, sigma=sigma)


def stated_uncertainty(observation: ObservationSet):
    """The sidecar's ``"uncertainty"`` that loads back to ``observation.sigma``: the one the
    set states where it gives that σ, else σ itself where it is one number, else ``"p%"``
    where σ is one share of the values. A ValueError for a σ that varies otherwise: the file
    format states one uncertainty for a whole set (fits/README.md)."""
    dimension = KIND_DIMENSIONS[observation.kind]
    values, sigma = observation.values, observation.sigma
    if observation.uncertainty is not None:
        try:
            absolute, relative = parse_uncertainty(observation.uncertainty, dimension)
        except ValueError:
            absolute = relative = None
        if absolute is not None and np.allclose(np.maximum(absolute, relative * np.abs(values)),
                                                sigma, rtol=1e-12, atol=0.0):
            return observation.uncertainty
    if np.all(sigma == sigma[0]):
        return float(sigma[0])
    if np.all(values != 0.0):
        share = sigma / np.abs(values)
        if np.allclose(share, share[0], rtol=1e-12, atol=0.0):
            return f"{float(share[0]) * 100.0!r}%"
    raise ValueError(f"observation set {observation.name!r}: sigma varies from point to point "
                     f"({np.min(sigma):g} to {np.max(sigma):g}) and is no one share of the "
                     "values: a file states one uncertainty for the whole set (a number or "
                     "'p%'; fits/README.md); write one set per σ")


def write_observation_set(observation: ObservationSet, directory, *, overwrite=False,
                          generator: dict | None = None):
    """Write ``name.csv`` + ``name.json`` (SI units) into ``directory``; returns both paths.
    What is written loads back to the same values and σ (:func:`stated_uncertainty`).

    Refuses (``FileExistsError``) to replace an existing file unless ``overwrite=True``; a
    ValueError, before anything is written, for a set that ``fit`` would refuse
    (``checked_set``) and a σ that the format cannot state.
    """
    check_bool("overwrite", overwrite)  # "no" replaced the files
    observation = checked_set(observation)
    uncertainty = stated_uncertainty(observation)  # None was written, and lost σ
    directory = Path(directory)
    csv_path = directory / f"{observation.name}.csv"
    json_path = directory / f"{observation.name}.json"
    has_csv = observation.x is not None
    for path in (json_path, csv_path) if has_csv else (json_path,):
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    meta = {"kind": observation.kind, "synthetic": observation.synthetic,
            "source": observation.source, "conditions": observation.conditions}
    if observation.kind == "deposit":
        meta.update(species=observation.species, c0=observation.c0)
    elif observation.sweep is not None:
        meta["sweep"] = observation.sweep
    if observation.kind == "intensity":
        meta["c0"] = observation.c0
    if not has_csv:
        meta["value"] = float(observation.values[0])
    meta["uncertainty"] = uncertainty
    if generator is not None:
        meta["generator"] = generator
    directory.mkdir(parents=True, exist_ok=True)
    with Staged(overwrite=True) as stage:  # the pair is renamed into place complete
        stage.path(json_path).write_text(json.dumps(meta, indent=2, ensure_ascii=False) + "\n",
                                         encoding="utf-8")
        if has_csv:
            rows = "".join(f"{a:.10g},{b:.10g}\n"
                           for a, b in zip(observation.x, observation.values, strict=True))
            stage.path(csv_path).write_text(rows, encoding="utf-8")
        stage.commit()
    return csv_path if has_csv else None, json_path
