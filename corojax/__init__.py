"""corojax: differentiable co-rotational finite elements in JAX.

Importing corojax enables float64 (``jax_enable_x64``): this is the one place the package changes global JAX
configuration. Build a model with ``Scene.build(dtype=jnp.float32)`` to run in single precision.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import (  # noqa: E402
    adjoint,
    assembly,
    batch,
    buckling,
    dynamics,
    elements,
    first_order,
    io,
    linalg,
    meshes,
    postprocess,
    progress,
    results,
    rotations,
    scenes,
    validation,
)
from .dynamics import (  # noqa: E402
    HHT,
    AbstractIntegrator,
    AbstractMass,
    ConsistentMass,
    LumpedMass,
    Midpoint,
    Modes,
    PrescribedMotion,
    RayleighDamping,
    TimeTable,
    Trajectory,
    dynamic_reactions,
    modes,
    simulate,
)
from .adjoint import CheckpointAdjoint  # noqa: E402
from .buckling import Buckling, linear_buckling  # noqa: E402
from .compilation import enable_compilation_cache  # noqa: E402
from .first_order import Diffrax  # noqa: E402
from .linalg import AutoSolver, Dense, SparseDirect  # noqa: E402
from .model import Model  # noqa: E402
from .postprocess import SectionForces, reactions, section_forces  # noqa: E402
from .progress import AbstractProgressMeter, NoProgressMeter, TextProgressMeter, TqdmProgressMeter  # noqa: E402
from .scene import Scene  # noqa: E402
from .sections import BeamSection, Material, SolidMaterial  # noqa: E402
from .statics import (  # noqa: E402
    RESULTS,
    ArcLengthPath,
    SolverError,
    StaticPath,
    StaticResult,
    arc_length,
    solve_static,
    with_preload,
)
from .tangents import AbstractTangent, AutodiffTangent, CRFTangent, ExactTangent, SymmetricCRFTangent  # noqa: E402

__version__ = "0.1.0"


def __getattr__(name):
    # ``cj.plot`` without ``import corojax.plot``: the figures module (and matplotlib, an optional extra) is imported
    # on first use only, so ``import corojax`` stays light and works without matplotlib.
    if name == "plot":
        import importlib  # noqa: PLC0415

        return importlib.import_module(".plot", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "SectionForces",
    "reactions",
    "section_forces",
    "postprocess",
    "Buckling",
    "linear_buckling",
    "buckling",
    "CheckpointAdjoint",
    "PrescribedMotion",
    "dynamics",
    "simulate",
    "dynamic_reactions",
    "modes",
    "Trajectory",
    "TimeTable",
    "RayleighDamping",
    "Modes",
    "LumpedMass",
    "ConsistentMass",
    "AbstractMass",
    "AbstractIntegrator",
    "HHT",
    "Midpoint",
    "Diffrax",
    "first_order",
    "io",
    "meshes",
    "AbstractTangent",
    "ArcLengthPath",
    "AutoSolver",
    "AutodiffTangent",
    "BeamSection",
    "Material",
    "CRFTangent",
    "Dense",
    "ExactTangent",
    "Model",
    "RESULTS",
    "Scene",
    "SolidMaterial",
    "SolverError",
    "SparseDirect",
    "StaticPath",
    "StaticResult",
    "SymmetricCRFTangent",
    "arc_length",
    "with_preload",
    "assembly",
    "batch",
    "enable_compilation_cache",
    "elements",
    "linalg",
    "results",
    "rotations",
    "validation",
    "scenes",
    "solve_static",
    "progress",
    "plot",
    "AbstractProgressMeter",
    "NoProgressMeter",
    "TextProgressMeter",
    "TqdmProgressMeter",
]
