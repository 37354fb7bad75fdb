"""The head camera: the Asus Xtion of Sec. 3.1.1 as a Drake ``RgbdSensor``.

640 x 480 colour and depth with the Xtion's 58 x 45 degree field of view (focal lengths
fx = 320 / tan 29 deg, fy = 240 / tan 22.5 deg), rendered by ``RenderEngineVtk`` (headless on
CPU).  The sensor sits on the robot's ``camera`` frame (Drake's convention: +z along the
optical axis, +x right, +y down).

Depth noise (:class:`DepthNoise`): the axial model that Nguyen, Izadi and Lovell (3DIMPVT 2012)
measured for the Kinect's structured light, which the Xtion shares:
sigma_z(z) = 1.2 mm + 1.9 mm * (z - 0.4 m)^2, independent per pixel, seeded per frame (the
same seed and frame time give the same noise).  Depth range 0.3-4 m: the Xtion specifies
0.8-3.5 m; we keep its far limit and relax the near one so that cubes at 0.5 m (the
perception benchmark's nearest) have depth, which the real sensor would lack.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera, LightParameter,
                              MakeRenderEngineVtk, RenderCameraCore, RenderEngineVtkParams)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, RgbdSensor

from ..plant.generate import CAMERA_FOV_DEG

__all__ = ["XTION", "CameraModel", "xtion_intrinsics", "depth_sigma", "add_renderer", "MakeHeadCamera",
           "DepthNoise", "RENDERER"]

RENDERER = "vtk"


@dataclass(frozen=True)
class CameraModel:
    width: int = 640
    height: int = 480
    fov_deg: tuple[float, float] = CAMERA_FOV_DEG  # horizontal, vertical
    near: float = 0.3
    far: float = 4.0

    @property
    def fx(self) -> float:
        return self.width / 2 / np.tan(np.radians(self.fov_deg[0]) / 2)

    @property
    def fy(self) -> float:
        return self.height / 2 / np.tan(np.radians(self.fov_deg[1]) / 2)

    @property
    def cx(self) -> float:
        return self.width / 2 - 0.5

    @property
    def cy(self) -> float:
        return self.height / 2 - 0.5

    def info(self) -> CameraInfo:
        return CameraInfo(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


XTION = CameraModel()


def xtion_intrinsics() -> np.ndarray:
    return XTION.K()


def depth_sigma(z) -> np.ndarray:
    """Axial depth noise [m] at range ``z`` [m] (Nguyen et al. 2012)."""
    z = np.asarray(z, float)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def add_renderer(scene_graph, name: str = RENDERER, light_direction=None, intensity: float = 1.0) -> str:
    """Register a VTK renderer; ``light_direction`` (world frame) gives one directional light
    instead of VTK's default head light."""
    if scene_graph.HasRenderer(name):
        return name
    params = RenderEngineVtkParams()
    if light_direction is not None:
        d = np.asarray(light_direction, float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"light_direction = {light_direction}: a finite, non-zero 3-vector is needed")
        params.lights = [LightParameter(type="directional", direction=d / np.linalg.norm(d), frame="world",
                                        intensity=float(intensity)),
                         LightParameter(type="directional", direction=[0, 0, 1], frame="camera", intensity=0.35)]
    scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
    return name


def MakeHeadCamera(parent_frame_id, X_PC: RigidTransform, camera: CameraModel = XTION,
                   renderer: str = RENDERER, show_window: bool = False) -> RgbdSensor:
    """An ``RgbdSensor`` at ``X_PC`` in the SceneGraph frame ``parent_frame_id``."""
    core = RenderCameraCore(renderer, camera.info(), ClippingRange(0.05, 10.0), RigidTransform())
    return RgbdSensor(parent_frame_id, X_PC, ColorRenderCamera(core, show_window),
                      DepthRenderCamera(core, DepthRange(camera.near, camera.far)))


class DepthNoise(LeafSystem):
    """Adds the axial noise of :func:`depth_sigma` to a 32F depth image.

    Input ``depth`` (ImageDepth32F), output ``noisy_depth`` (ImageDepth32F).  Pixels with no
    return (inf, 0 or NaN) stay as they are.  Noise is drawn from a generator seeded by
    (``seed``, frame time in ms), so a frame is reproducible and no state is kept outside the
    context.
    """

    def __init__(self, camera: CameraModel = XTION, seed: int = 0):
        super().__init__()
        self._camera = camera
        self._seed = int(seed)
        blank = ImageDepth32F(camera.width, camera.height)
        self._depth = self.DeclareAbstractInputPort("depth", AbstractValue.Make(blank))
        self.DeclareAbstractOutputPort("noisy_depth", lambda: AbstractValue.Make(ImageDepth32F(camera.width, camera.height)),
                                       self._calc)

    def _calc(self, context, output):
        image = self._depth.Eval(context)
        z = np.array(image.data, dtype=np.float32, copy=True)
        rng = np.random.default_rng([self._seed, int(round(context.get_time() * 1000))])
        valid = np.isfinite(z) & (z > 0)
        z[valid] += (rng.standard_normal(int(valid.sum())) * depth_sigma(z[valid])).astype(np.float32)
        out = output.get_mutable_value()
        out.mutable_data[:] = z
