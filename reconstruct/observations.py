"""TactileObservations: what a reconstruction method may see of an object (world frame, metres).

Built from a dataset's TouchSet (the first K touches) and its sensor description only: never
from the ground-truth mesh, its centre or its scale. Virtual camera (docs/dataset.md): OpenCV
pinhole ``camera_offset`` behind the gel along sensor -z, looking along +z,
fx = fy = camera_offset / pixel_size, cx = cols / 2, cy = rows / 2; the pixel (row v, col u)
with z-depth d back-projects to the sensor point
``(d (u + 0.5 - cx) / fx, d (v + 0.5 - cy) / fy, d - camera_offset)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from reconstruct.perception import perceive_touches, split_name
from reconstruct.virtual_camera import VirtualCamera
from tactbench.dataset import TouchSet
from tactbench.errors import TactbenchError

__all__ = ["TactileObservations", "VirtualCamera"]


@dataclass(frozen=True, eq=False)
class TactileObservations:
    """K touches as geometry in the world frame (metres).

    Attributes:
        camera: the virtual camera shared by all touches.
        perception: how depth/normal/mask were obtained ("oracle" = the simulator's own,
            else the learned perception's name).
        rgb: (K,H,W,3) uint8 tactile images.
        depth: (K,H,W) float32 virtual-camera z-depth, 0 where no contact.
        mask: (K,H,W) bool pixels with a contact depth (depth > 0).
        normal: (K,H,W,3) float32 unit outward surface normals in the WORLD frame (0 off mask).
        pose: (K,4,4) float64 world_T_sensor.
        contact_point: (K,3) float64 world point each touch aimed at.
        press_depth: (K,) float32 metres pressed.
        points: (N,3) float64 world points of every contact pixel (touch-major, row-major).
        point_normals: (N,3) float64 their unit world normals.
        point_touch: (N,) int index of the touch each point came from.
        approach_start: (K,3) float64 world point where each touch's free straight approach
            began (active touch; None when the touches do not say): the sensor's tube from
            there to ``APPROACH_CLEARANCE`` before the contact point held no object.
    """

    camera: VirtualCamera
    perception: str
    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    normal: np.ndarray
    pose: np.ndarray
    contact_point: np.ndarray
    press_depth: np.ndarray
    points: np.ndarray
    point_normals: np.ndarray
    point_touch: np.ndarray
    approach_start: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.pose.shape[0])

    @classmethod
    def from_touches(
        cls, touches: TouchSet, sensor: dict[str, Any], perception: str = "oracle"
    ) -> TactileObservations:
        """Observations of all touches in ``touches`` (use ``touches.head(k)`` for the first k).

        ``perception="oracle"`` takes the dataset's depth and normal maps; a learned perception
        ("unet", "mlp-poisson", "<kind>:PATH") sees only ``rgb`` and ``no_contact``, and each
        touch's contact point is then the mean of its perceived points (the sensor's gel
        centre when it perceived none).
        """
        kind, _ = split_name(perception)
        cam = VirtualCamera.from_sensor(sensor)
        if touches.image_shape != (cam.rows, cam.cols):
            raise TactbenchError(
                f"touch images are {touches.image_shape[0]}x{touches.image_shape[1]} but the "
                f"sensor is {cam.rows}x{cam.cols}; the dataset is inconsistent, regenerate it"
            )
        depth, normal, _ = perceive_touches(perception, touches, sensor)
        contact_point = touches.contact_point if kind == "oracle" else None
        obs = cls.from_camera_maps(cam, perception, touches.rgb, depth, normal, touches.pose,
                                   touches.press_depth, contact_point)
        if touches.approach_start is None:
            return obs
        return replace(obs, approach_start=np.asarray(touches.approach_start, np.float64))

    @classmethod
    def from_camera_maps(
        cls, cam: VirtualCamera, perception: str, rgb: np.ndarray, depth: np.ndarray,
        normal: np.ndarray, pose: np.ndarray, press_depth: np.ndarray,
        contact_point: np.ndarray | None = None,
    ) -> TactileObservations:
        """Observations from per-camera-pixel depth (K,H,W) and sensor-frame normals (K,H,W,3);
        ``contact_point`` None = the mean of each touch's points."""
        mask = depth > 0  # the virtual camera's view of the contact (perspective)
        depth = np.where(mask, depth, 0).astype(np.float32)
        k_idx, r_idx, c_idx = np.nonzero(mask)
        pose = np.asarray(pose, dtype=np.float64)
        n_pts = np.einsum("nij,nj->ni", pose[k_idx, :3, :3],
                          normal[k_idx, r_idx, c_idx].astype(np.float64))
        n_pts /= np.maximum(np.linalg.norm(n_pts, axis=1, keepdims=True), 1e-12)
        n_world = np.zeros((*mask.shape, 3), dtype=np.float32)
        n_world[k_idx, r_idx, c_idx] = n_pts
        cam_pts = cam.pixel_rays()[r_idx, c_idx] * depth[k_idx, r_idx, c_idx, None]
        world_T_cam = pose @ cam.sensor_T_camera()
        world_pts = np.einsum("nij,nj->ni", world_T_cam[k_idx, :3, :3], cam_pts)
        world_pts += world_T_cam[k_idx, :3, 3]
        if contact_point is None:
            contact_point = pose[:, :3, 3].copy()
            count = np.bincount(k_idx, minlength=len(pose))
            for axis in range(3):
                total = np.bincount(k_idx, world_pts[:, axis], minlength=len(pose))
                contact_point[count > 0, axis] = total[count > 0] / count[count > 0]
        return cls(
            camera=cam,
            perception=perception,
            rgb=rgb,
            depth=depth,
            mask=mask,
            normal=n_world,
            pose=pose,
            contact_point=np.asarray(contact_point, dtype=np.float64),
            press_depth=press_depth,
            points=world_pts,
            point_normals=n_pts,
            point_touch=k_idx.astype(np.int64),
        )

    def world_T_camera(self) -> np.ndarray:
        """(K,4,4) camera poses in the world frame."""
        return self.pose @ self.camera.sensor_T_camera()

    def rays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-pixel world rays of every touch.

        Returns origins (K,3) (camera centres), unit directions (K,H,W,3) and ranges (K,H,W):
        the distance along the ray to the contact surface (0 where there is no contact).
        """
        cams = self.world_T_camera()
        d_cam = self.camera.pixel_rays()
        length = np.linalg.norm(d_cam, axis=-1)
        d_world = np.einsum("kij,hwj->khwi", cams[:, :3, :3], d_cam / length[..., None])
        return cams[:, :3, 3], d_world, self.depth * length[None].astype(np.float32)

    def subsample(self, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """At most ``n`` contact points and normals, chosen uniformly without replacement."""
        if len(self.points) <= n:
            return self.points, self.point_normals
        idx = np.sort(np.random.default_rng(seed).choice(len(self.points), n, replace=False))
        return self.points[idx], self.point_normals[idx]

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) and radius of a sphere around all contact points (bbox centre, max reach)."""
        if len(self.points) == 0:
            raise ValueError("no contact points")
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        c = (lo + hi) / 2
        return c, float(np.linalg.norm(self.points - c, axis=1).max())
