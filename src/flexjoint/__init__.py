"""flexjoint: elastic-joint robots (Tomei 1991) from energies to proofs to compiled simulation.

Light on import: SymPy, CasADi and numpy load with the first name that needs them.
"""

from __future__ import annotations

import importlib

from .errors import FlexjointError, RobotFileError, UsageError

# bound now, not lazily: importing the submodule flexjoint.simulate (as paper.py does) would
# otherwise leave the name `simulate` pointing at the module (numpy only, no SymPy/CasADi)
from .simulate import Simulation, Trajectory, parameter_vector, simulate  # noqa: E402

# public name -> the module that defines it (imported on first access)
_LAZY = {
    "ElasticJointModel": "model", "derive": "model",
    "PropertyReport": "properties", "check_properties": "properties",
    "Robot": "robot", "available": "robot", "load_robot": "robot",
    "casadi_functions": "functions",
}

__all__ = [
    "ElasticJointModel", "FlexjointError", "PropertyReport", "Robot", "RobotFileError",
    "Simulation", "Trajectory", "UsageError", "available", "casadi_functions",
    "check_properties", "derive", "load_robot", "parameter_vector", "simulate",
]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    try:  # flexjoint.model etc. without an explicit import, as before
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(__all__))
