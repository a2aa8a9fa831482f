"""Cartesian variable impedance control (S8-S14)."""

from srlvic.control.impedance import ImpedanceController
from srlvic.control.stiffness import (
    damping_from_inertia,
    damping_from_stiffness,
    denormalise_action,
    stiffness_projection,
)

__all__ = [
    "ImpedanceController",
    "damping_from_inertia",
    "damping_from_stiffness",
    "denormalise_action",
    "stiffness_projection",
]
