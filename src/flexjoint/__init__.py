"""flexjoint: elastic-joint robots (Tomei 1991) from energies to proofs to compiled simulation."""

from .errors import FlexjointError, RobotFileError, UsageError
from .model import ElasticJointModel, derive
from .properties import PropertyReport, check_properties
from .robot import Robot, available, load_robot

__all__ = [
    "ElasticJointModel", "FlexjointError", "PropertyReport", "Robot", "RobotFileError",
    "UsageError", "available", "check_properties", "derive", "load_robot",
]
__version__ = "0.1.0"
