"""Recalibration of the five scaling constants from data (``segjax.fitting``).

Load observation sets (``load_observations``: WebPlotDigitizer CSV + JSON sidecar, see
``fits/README.md``), fit them (``fit``: weighted least squares in log-constants with optax
L-BFGS or Adam), and read what the data determine (``FitResult.identifiability``: Gauss–Newton
matrix, eigen-directions, standard errors, correlations) and what follows for any prediction
(``intensity_uncertainty``, ``propagate_uncertainty``: the delta method). Beyond error bars,
``sample_posterior`` draws from the posterior of the constants under explicit priors (NUTS,
BlackJAX: ``pip install 'segjax[bayes]'``), and the draws give predictive bands, the
distribution of the critical rise velocity and maps of the probability that a fill is mixed
(``predictive_curves``, ``critical_rate_distribution``, ``mixing_probability_map``).
"""

from ._data import KINDS as KINDS
from ._data import DataFormatError as DataFormatError
from ._data import ObservationSet as ObservationSet
from ._data import load_observation_set as load_observation_set
from ._data import load_observations as load_observations
from ._identifiability import Identifiability as Identifiability
from ._identifiability import describe_direction as describe_direction
from ._identifiability import intensity_uncertainty as intensity_uncertainty
from ._identifiability import propagate_uncertainty as propagate_uncertainty
from ._loss import Problem as Problem
from ._loss import TabulatedModel as TabulatedModel
from ._loss import build_problem as build_problem
from ._loss import predictions as predictions
from ._loss import residuals as residuals
from ._optimize import IdentifiabilityWarning as IdentifiabilityWarning
from ._optimize import fit as fit
from ._posterior import POSTERIOR_GRID as POSTERIOR_GRID
from ._posterior import PosteriorWarning as PosteriorWarning
from ._posterior import sample_posterior as sample_posterior
from ._posterior_report import plot_bands as plot_bands
from ._posterior_report import plot_corner as plot_corner
from ._posterior_report import write_posterior_report as write_posterior_report
from ._posterior_result import Diagnostics as Diagnostics
from ._posterior_result import Posterior as Posterior
from ._predictive import CriticalRateDistribution as CriticalRateDistribution
from ._predictive import MixingMap as MixingMap
from ._predictive import critical_rate_distribution as critical_rate_distribution
from ._predictive import intensity_draws as intensity_draws
from ._predictive import mixing_probability_map as mixing_probability_map
from ._predictive import predictive_curves as predictive_curves
from ._priors import LogNormalPrior as LogNormalPrior
from ._priors import default_priors as default_priors
from ._report import plot_fit as plot_fit
from ._report import write_report as write_report
from ._result import FitResult as FitResult
from ._shipped import refit_shipped_data as refit_shipped_data
from ._shipped import shipped_data_dir as shipped_data_dir
from ._synthetic import synthetic_set as synthetic_set
from ._synthetic import write_observation_set as write_observation_set
