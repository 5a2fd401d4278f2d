"""potentia: particle systems from potential functions and their exact derivatives.

The specification is Khungurn's note "Derivatives of Potential Functions for
Physical Simulation" (2019); each term's docstring names the section it
implements.
"""

from .adjoint import Loss, PositionLoss, gradients
from .assembly import JacobianAccumulator
from .conformance import TermReport, check_term
from .diagnostics import DerivativeReport, check_derivatives
from .errors import SimulationError
from .fitting import FitResult, fit
from .integrators import INTEGRATORS, ImplicitEuler, Integrator
from .io import load
from .io.exports import export
from .motion import RigidMotion
from .rest_shape import SagFreeReport, sag_free
from .scenes.strands import StrandMaterial, strands
from .simulator import Simulator, Trajectory
from .sweep import sweep
from .system import ParticleSystem
from .terms import (
    AllPairsPowerLaw,
    BendDamper,
    BendSpring,
    Constraint,
    CutoffPair,
    Distance,
    DistanceSquared,
    Drag,
    ElasticRod,
    Gravity,
    Gust,
    HairInteraction,
    LennardJones,
    MeshCollider,
    Plane,
    PowerLaw,
    RadialPair,
    Sphere,
    Spring,
    Term,
    Wind,
    ZeroLengthSpring,
)

__version__ = "0.1.0"

__all__ = [
    "TermReport",
    "INTEGRATORS",
    "AllPairsPowerLaw",
    "BendDamper",
    "BendSpring",
    "Constraint",
    "CutoffPair",
    "DerivativeReport",
    "Distance",
    "DistanceSquared",
    "Drag",
    "ElasticRod",
    "FitResult",
    "Gravity",
    "Gust",
    "HairInteraction",
    "ImplicitEuler",
    "Integrator",
    "JacobianAccumulator",
    "LennardJones",
    "Loss",
    "MeshCollider",
    "ParticleSystem",
    "Plane",
    "PositionLoss",
    "PowerLaw",
    "RadialPair",
    "RigidMotion",
    "SagFreeReport",
    "SimulationError",
    "Simulator",
    "Sphere",
    "Spring",
    "StrandMaterial",
    "Term",
    "Trajectory",
    "Wind",
    "ZeroLengthSpring",
    "__version__",
    "check_derivatives",
    "check_term",
    "export",
    "fit",
    "gradients",
    "load",
    "sag_free",
    "strands",
    "sweep",
]
