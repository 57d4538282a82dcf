"""``fit(grid="table")``: the model's I_d off the tabulated intensity.

Data made by the table itself at known constants, beyond the paper's band (Pe up to ≈ 800,
where the default grid's ∂I_d/∂Pe is lost), must give back those constants; the model must be
the table, not a solve (data of the solver would leave a bias of the grid's size); what the
table cannot predict is refused by name."""

import dataclasses
import json

import numpy as np
import pytest

import segjax
from segjax.fitting import intensity_uncertainty, sample_posterior, synthetic_set, write_report

TRUE = segjax.ScalingConstants(C_S=1.0, C_delta=4.1, beta_delta=0.35, C_D=0.02, beta_D=1.42)
RISE = np.geomspace(1e-3, 3e-2, 6)  # v_r, m/s


def _table_sets(constants=TRUE, c0=0.5):
    """Two I_d sweeps whose values are the table's at ``constants``, and δ, D, |S| values."""
    sets, peclet = [], []
    for L in (0.5, 2.0):
        template = synthetic_set(f"I_L{L:g}", "intensity",
                                 {"d_s": 1e-3, "d_l": 2e-3, "L": L, "alpha_deg": 24.0},
                                 sweep="v_r", x=RISE, uncertainty=0.005, constants=constants,
                                 grid=segjax.Grid(num_x=24, num_z=12), c0=c0)
        lam, pe = segjax.dimensionless(*template.control_parameters(), constants)
        peclet.append(np.asarray(pe))
        values = np.asarray(segjax.tabulated_intensity(lam, pe, c0=c0))
        sets.append(dataclasses.replace(template, values=values))
    peclet = np.concatenate(peclet)
    assert np.all(peclet > 1.0) and np.all(peclet < 1e3) and peclet.max() > 300.0
    for kind, sigma in (("delta", "5%"), ("D", "10%"), ("S", "10%")):
        sets.append(synthetic_set(kind, kind, {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                                  x=np.geomspace(1e-4, 3e-3, 6), uncertainty=sigma,
                                  constants=constants))
    return sets


@pytest.fixture(scope="module")
def table_fit():
    sets = _table_sets()
    return sets, segjax.fit(sets, grid="table", progress=False)


def test_table_fit_recovers_the_constants_of_table_made_data(table_fit):
    """From the paper's constants (C_S 0.3 → 1.0, C_D 0.1 → 0.02) to the data's, every one
    within 1e-5 relative, χ² ≈ 0, all five determined."""
    sets, result = table_fit
    assert result.converged and result.determined
    for name in segjax.CONSTANT_NAMES:
        assert getattr(result.constants, name) == pytest.approx(getattr(TRUE, name), rel=1e-5)
    assert result.reduced_chi2 < 1e-8
    assert result.unresolved_conditions == 0
    assert "tabulated intensity" in result.summary()


def test_table_made_data_tell_the_table_from_a_solve(table_fit):
    """What makes the recovery above a test of the model: the default grid's I_d at the true
    constants misses these data by more than their σ (a fit on it could not return the
    constants to 1e-5), so the fit's model must be the table."""
    sets, _ = table_fit
    misses = []
    for s in sets[:2]:
        lam, pe = segjax.dimensionless(*s.control_parameters(), TRUE)
        solved = np.asarray(segjax.intensity(lam, pe, c0=s.c0, warn=False))
        misses.append(np.abs(solved - s.values) / s.sigma)
    assert np.max(np.concatenate(misses)) > 2.0


def test_intensity_uncertainty_of_a_table_fit_reads_the_table(table_fit, tmp_path):
    sets, result = table_fit
    value, std = intensity_uncertainty(result, 1e-3, 2e-3, 1e-3, 0.5)
    lam, pe = segjax.dimensionless(1e-3, 2e-3, 1e-3, 0.5, result.constants)
    assert float(value) == pytest.approx(float(segjax.tabulated_intensity(lam, pe)), abs=1e-12)
    assert 0.0 < float(std) < 0.05
    with pytest.raises(ValueError, match="outside the table.*lam must be in"):
        intensity_uncertainty(result, 1e-3, 2e-3, 1e-3, 50.0)
    json_path, png_path = write_report(result, sets, tmp_path)
    report = json.loads(json_path.read_text())
    assert report["fit"]["grid"]["kind"] == "tabulated_intensity"
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table_fit_refuses_what_the_table_cannot_predict():
    deposit = synthetic_set("profile", "deposit", {"d_s": 1e-3, "d_l": 2e-3, "L": 0.5,
                                                   "q": 1e-3},
                            x=np.linspace(0.05, 0.95, 5), uncertainty=0.02,
                            grid=segjax.Grid(num_x=24, num_z=12))
    with pytest.raises(ValueError, match=r"grid='table'.*deposit sets \['profile'\]"):
        segjax.fit([deposit], grid="table", progress=False)
    slow = synthetic_set("slow", "intensity", {"d_s": 1e-3, "d_l": 2e-3, "L": 30.0},
                         sweep="q", x=[1e-5, 1e-4], uncertainty=0.01,
                         grid=segjax.Grid(num_x=24, num_z=12))
    with pytest.raises(ValueError, match=r"set 'slow' .*outside the table's domain: (lam|pe) "):
        segjax.fit([slow], grid="table", progress=False)
    with pytest.raises(ValueError, match="'table'"):
        segjax.fit([slow], grid="tables", progress=False)


def test_posterior_refuses_a_table_fit(table_fit):
    sets, result = table_fit
    with pytest.raises(ValueError, match="grid='table'"):
        sample_posterior(sets, fit_result=result, progress=False)
