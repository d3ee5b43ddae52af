"""Rays, cameras and NeuS volume rendering (depth, normals, normal maps) for reconstruction."""

from reconstruct.render.neus import (
    PROFILES,
    NeuSConfig,
    SDFLike,
    get_profile,
    inv_s_from_variance,
    render_rays,
    sphere_trace,
)
from reconstruct.render.rasterise import (
    Hits,
    closest_points,
    mesh_scene,
    rasterise,
    vertex_normals,
)
from reconstruct.render.rays import (
    Rays,
    fov_intrinsics,
    look_at,
    object_fov,
    orbit_cameras,
    orbit_poses,
    pinhole_rays,
    pixel_footprint,
    ray_sphere_interval,
)
from reconstruct.render.views import (
    camera_normals,
    encode_nearness,
    encode_normal_map,
    encode_views,
    render_depth_map,
    render_normal_maps,
    render_pinhole,
)

__all__ = [
    "Hits",
    "camera_normals",
    "closest_points",
    "mesh_scene",
    "rasterise",
    "vertex_normals",
    "PROFILES",
    "NeuSConfig",
    "Rays",
    "SDFLike",
    "encode_nearness",
    "encode_normal_map",
    "encode_views",
    "fov_intrinsics",
    "get_profile",
    "inv_s_from_variance",
    "look_at",
    "object_fov",
    "orbit_cameras",
    "orbit_poses",
    "pinhole_rays",
    "pixel_footprint",
    "ray_sphere_interval",
    "render_depth_map",
    "render_normal_maps",
    "render_pinhole",
    "render_rays",
    "sphere_trace",
]
