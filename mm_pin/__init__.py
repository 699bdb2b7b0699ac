"""mm_pin: nonlinear disturbance decoupling for a nonholonomic mobile manipulator, on Pinocchio.

The public API is re-exported here; see the README for a tour.
"""

from .dynamics import ReducedDynamics, block_diagonal_disturbance
from .errors import (
    InertiaError,
    InputError,
    MissingDependency,
    MmPinError,
    NameNotFound,
    ParameterError,
    ResultFileError,
    SingularityError,
    UrdfError,
)
from .limits import GripBound, Limits, limits_of
from .model import COORDINATE_NAMES, DISTURBANCE_NAMES, INPUT_NAMES, ZETA_NAMES, MobileManipulator
from .outputs import Outputs
from .params import PaperParams
from .qp import LimitAwareController
from .scenario import SIMULATION_I, Scenario
from .urdf import build_urdf, check_inertials

__version__ = "0.1.0"

__all__ = [
    "COORDINATE_NAMES",
    "DISTURBANCE_NAMES",
    "INPUT_NAMES",
    "ZETA_NAMES",
    "GripBound",
    "InertiaError",
    "InputError",
    "LimitAwareController",
    "Limits",
    "MissingDependency",
    "MmPinError",
    "MobileManipulator",
    "NameNotFound",
    "Outputs",
    "PaperParams",
    "ParameterError",
    "ReducedDynamics",
    "ResultFileError",
    "SIMULATION_I",
    "Scenario",
    "SingularityError",
    "UrdfError",
    "block_diagonal_disturbance",
    "build_urdf",
    "check_inertials",
    "limits_of",
    "__version__",
]
