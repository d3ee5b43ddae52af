"""Geometry for neural reconstruction: scene bound, hash-grid encoding, SDF field, extraction.

All in torch (CPU, fp32), world frame in metres, SDF negative inside, outward normals +grad.
"""

from reconstruct.geometry.bound import SceneBound, bound_from_points, uniform_in_bound
from reconstruct.geometry.extract import extract_mesh, sample_grid, sample_grid_near
from reconstruct.geometry.grid_sdf import GridSDF
from reconstruct.geometry.hash_grid import (
    PROFILES,
    HashEncoding,
    HashGridConfig,
    get_grid_profile,
)
from reconstruct.geometry.marching_tets import TetSurface, marching_tets
from reconstruct.geometry.sdf_field import (
    SDF_PROFILES,
    SDFField,
    SDFFieldConfig,
    SmoothedNormals,
    get_sdf_profile,
)
from reconstruct.geometry.surface import (
    face_adjacency,
    face_normals,
    sample_triangles,
    triangle_areas,
)
from reconstruct.geometry.tet_grid import TetGrid, band_tet_grid

__all__ = [
    "PROFILES",
    "GridSDF",
    "SDF_PROFILES",
    "HashEncoding",
    "HashGridConfig",
    "SDFField",
    "SDFFieldConfig",
    "SmoothedNormals",
    "SceneBound",
    "TetGrid",
    "TetSurface",
    "band_tet_grid",
    "face_adjacency",
    "face_normals",
    "marching_tets",
    "bound_from_points",
    "sample_triangles",
    "triangle_areas",
    "uniform_in_bound",
    "extract_mesh",
    "get_grid_profile",
    "get_sdf_profile",
    "sample_grid",
    "sample_grid_near",
]
