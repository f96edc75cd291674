"""fdem_core: a 2D combined finite-discrete element (FDEM) core for crushable granular materials.

Particles are 4-node quad meshes (plane strain, St Venant–Kirchhoff, one-point integration with
hourglass control); cohesive interface elements (CIEs) on internal edges model breakage; particles
and fragments interact by penalty contact with Coulomb friction; explicit central-difference time
integration compiled with Numba. See ``DESIGN.md`` of the project for the physics.
"""
# ruff: noqa: E402  (the Numba cache folder must be set before any kernel module is imported)

from ._numba_cache import configure_numba_cache

configure_numba_cache()

from .cohesive import CohesiveLaw, traction_separation_path
from .membrane import Membrane, add_membranes
from .mesh import Mesh, combine_meshes, element_edges, insert_cohesive_elements, make_mesh
from .meshing import (mesh_disc, mesh_polygon, mesh_rectangle, polygon_area, quad_quality,
                      quality_summary, regular_polygon)
from .parameters import (CohesiveParameters, ContactParameters, Material, SolverParameters,
                         parameters_from_config)
from .simulation import Simulation, SimulationError

__version__ = "0.1.0"

__all__ = [
    "CohesiveLaw", "CohesiveParameters", "ContactParameters", "Material", "Membrane", "Mesh",
    "Simulation", "SimulationError", "SolverParameters", "__version__", "add_membranes",
    "combine_meshes", "element_edges",
    "insert_cohesive_elements", "make_mesh", "mesh_disc", "mesh_polygon", "mesh_rectangle",
    "parameters_from_config", "polygon_area", "quad_quality", "quality_summary",
    "regular_polygon", "traction_separation_path",
]
