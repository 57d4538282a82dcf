"""segjax: segregation of size-bidisperse granular mixtures in quasi-2D bounded heaps.

The forward model of Schlick, Fan, Isner, Umbanhowar, Ottino & Lueptow (AIChE J. 2015): control
parameters → kinematic laws (S, δ, D) → (Λ, Pe) → a conservative steady march over the flowing
layer → the deposit c(x, −1) and Danckwerts' intensity of segregation I_d. Float64 by default.
"""

import os as _os

import jax as _jax

if _os.environ.get("SEGJAX_ENABLE_X64", "1") != "0":
    _jax.config.update("jax_enable_x64", True)

from . import fitting as fitting
from ._cache import enable_compilation_cache as enable_compilation_cache
from ._constants import CONSTANT_NAMES as CONSTANT_NAMES
from ._constants import GRAVITY as GRAVITY
from ._constants import PAPER_CONSTANTS as PAPER_CONSTANTS
from ._constants import ScalingConstants as ScalingConstants
from ._contour import Contour as Contour
from ._contour import intensity_contour as intensity_contour
from ._cpu import configure_cpu as configure_cpu
from ._critical import CriticalRate as CriticalRate
from ._critical import critical_mass_feed as critical_mass_feed
from ._critical import critical_rise_velocity as critical_rise_velocity
from ._flow import column_geometry as column_geometry
from ._grid import Grid as Grid
from ._intensity import MIXED_THRESHOLD as MIXED_THRESHOLD
from ._intensity import intensity_from_profile as intensity_from_profile
from ._intensity import intensity_of_segregation as intensity_of_segregation
from ._intensity import quadrature_weights as quadrature_weights
from ._kinematics import DEFAULT_HEAP_ANGLE_DEG as DEFAULT_HEAP_ANGLE_DEG
from ._kinematics import Kinematics as Kinematics
from ._kinematics import dimensionless as dimensionless
from ._kinematics import flow_rate_from_mass_feed as flow_rate_from_mass_feed
from ._kinematics import flow_rate_from_rise_velocity as flow_rate_from_rise_velocity
from ._kinematics import kinematics as kinematics
from ._kinematics import rise_velocity_from_flow_rate as rise_velocity_from_flow_rate
from ._phase import PhaseMap as PhaseMap
from ._phase import phase_map as phase_map
from ._refined import RefinedIntensity as RefinedIntensity
from ._refined import refined_intensity as refined_intensity
from ._refined_deposit import RefinedDeposit as RefinedDeposit
from ._refined_deposit import refined_deposit as refined_deposit
from ._solve import Solution as Solution
from ._solve import SolveStatus as SolveStatus
from ._solve import intensity as intensity
from ._solve import solve as solve
from ._table import tabulated_intensity as tabulated_intensity
from .fitting import FitResult as FitResult
from .fitting import fit as fit
from .fitting import load_observations as load_observations

__version__ = "0.1.0"
