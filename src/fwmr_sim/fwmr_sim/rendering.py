"""
The robot's camera and the two renderers of the flat textured floor it looks at.

Camera (the defaults of ``simulation.SimConfig``, mirrored by ``camera_link`` in the URDF): a
pinhole with square pixels, 480 x 360, vertical field of view 0.96 rad (55 deg; horizontal
69.5 deg), its optical centre 0.10 m ahead of ``base_link`` and 0.20 m above the floor (0.167 m
above ``base_link``), pitched down 0.96 rad (55 deg). The image sees only floor (its top row
looks 27.5 deg below the horizon): a trapezoid from 0.026 m to 0.384 m ahead of the lens,
0.248 m wide at the bottom row (0.52 mm/px), 0.339 m at the centre row and 0.533 m at the top
row (1.11 mm/px). The optical axis meets the floor 0.14 m ahead of the lens (0.24 m ahead of
``base_link``, the "camera footprint centre"); along the centre row one pixel is 0.706 mm on
the floor (1416 px/m).

Renderers (same interface: ``render(pose) -> (H, W, 3) rgb uint8``):

* :class:`FastFloorRenderer` (``'fast'``): the floor is a plane, so the camera sees it through a
  homography; ``cv2.warpPerspective`` maps the floor raster straight into the image (bilinear),
  outside the raster the floor colour. About 0.15 ms at 480 x 360.
* :class:`TinyFloorRenderer` (``'tiny'``): PyBullet's TinyRenderer drawing the floor body (a
  quad mesh with UV coordinates, textured with the raster) in the simulation's own client, flat
  lighting (ambient 1, no diffuse, specular or shadow) so that the pixels are the texture's
  colours. About 45 ms.
"""

from dataclasses import dataclass
from functools import cached_property
import math
import os
from pathlib import Path
from typing import Optional, Protocol, Tuple

import cv2
from fwmr_sim.quiet_pybullet import pybullet
import numpy as np

RENDERERS = ('fast', 'tiny')
# Closer than anything the camera can see (0.2 m away at least) and farther than the top row.
TINY_NEAR_PLANE = 0.01
TINY_FAR_PLANE = 5.0


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class CameraPose:
    """The optical frame in the world: ``centre`` (3,) m and ``rotation`` (3, 3) optical->world."""

    centre: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class CameraModel:
    """
    A pinhole camera fixed to ``base_link``.

    ``forward`` and ``mount_height``: the optical centre's offset along base_link x and z (m);
    ``tilt``: pitch below the horizon (rad); ``vertical_fov`` (rad); image size in pixels.
    The optical frame follows ROS: z along the optical axis, x to the image right, y down.
    """

    width: int
    height: int
    vertical_fov: float
    forward: float
    mount_height: float
    tilt: float

    @property
    def focal_length(self) -> float:
        """Focal length in pixels (the same along x and y)."""
        return (self.height / 2.0) / math.tan(self.vertical_fov / 2.0)

    # The fixed matrices are computed once (read-only): every step needs them.
    @cached_property
    def intrinsics(self) -> np.ndarray:
        """
        Return the 3 x 3 camera matrix K.

        The principal point is the image centre in pixel-centre coordinates ((W-1)/2, (H-1)/2),
        as OpenCV and ``sensor_msgs/CameraInfo`` count pixels.
        """
        f = self.focal_length
        return _read_only(np.array([[f, 0.0, (self.width - 1) / 2.0],
                                    [0.0, f, (self.height - 1) / 2.0],
                                    [0.0, 0.0, 1.0]]))

    @cached_property
    def _inverse_intrinsics(self) -> np.ndarray:
        return _read_only(np.linalg.inv(self.intrinsics))

    @cached_property
    def mount_rotation(self) -> np.ndarray:
        """Return the optical-frame-to-base_link rotation."""
        cos_t, sin_t = math.cos(self.tilt), math.sin(self.tilt)
        optical_z = np.array([cos_t, 0.0, -sin_t])
        optical_x = np.array([0.0, -1.0, 0.0])
        return _read_only(np.column_stack([optical_x, np.cross(optical_z, optical_x),
                                           optical_z]))

    @cached_property
    def _mount_offset(self) -> np.ndarray:
        return _read_only(np.array([self.forward, 0.0, self.mount_height]))

    def pose_in_world(self, base_position: np.ndarray, base_rotation: np.ndarray) -> CameraPose:
        """Return the optical frame's world pose for a ``base_link`` pose."""
        return CameraPose(base_position + base_rotation @ self._mount_offset,
                          base_rotation @ self.mount_rotation)

    def floor_homography(self, pose: CameraPose) -> np.ndarray:
        """Return H mapping a floor point (x, y, 1) (z = 0, world metres) to (u, v, 1) pixels."""
        world_to_camera = pose.rotation.T
        return self.intrinsics @ np.column_stack(
            [world_to_camera[:, 0], world_to_camera[:, 1], -world_to_camera @ pose.centre])

    def floor_point(self, pose: CameraPose, u: float, v: float) -> Optional[np.ndarray]:
        """Return the floor point (x, y) seen at pixel (u, v), or None above the horizon."""
        ray = pose.rotation @ (self._inverse_intrinsics @ np.array([u, v, 1.0]))
        if ray[2] >= 0.0:
            return None
        return (pose.centre - ray * (pose.centre[2] / ray[2]))[:2]

    def footprint_centre(self, pose: CameraPose) -> Optional[np.ndarray]:
        """Return the floor point (x, y) at the image centre (where the optical axis hits)."""
        return self.floor_point(pose, (self.width - 1) / 2.0, (self.height - 1) / 2.0)


@dataclass(frozen=True)
class FloorTexture:
    """
    The floor's appearance: a raster laid flat on z = 0.

    ``image``: (H, W) grey or (H, W, 3) rgb uint8, row 0 the far (+y) edge as in a map_server
    map; ``origin``: world (x, y) of the raster's lower-left corner; ``resolution`` m/pixel.
    """

    image: np.ndarray
    origin: Tuple[float, float]
    resolution: float

    def rgb(self) -> np.ndarray:
        """Return the raster as (H, W, 3) rgb uint8."""
        if self.image.ndim == 2:
            return cv2.cvtColor(self.image, cv2.COLOR_GRAY2RGB)
        return self.image

    def pixel_to_floor(self) -> np.ndarray:
        """Return the 3 x 3 matrix from raster pixel centres (col, row, 1) to floor (x, y, 1)."""
        rows = self.image.shape[0]
        res = self.resolution
        return np.array([[res, 0.0, self.origin[0] + 0.5 * res],
                         [0.0, -res, self.origin[1] + (rows - 0.5) * res],
                         [0.0, 0.0, 1.0]])

    def extent(self) -> Tuple[float, float, float, float]:
        """Return the raster's (x_min, y_min, x_max, y_max) on the floor in metres."""
        rows, cols = self.image.shape[:2]
        return (self.origin[0], self.origin[1],
                self.origin[0] + cols * self.resolution, self.origin[1] + rows * self.resolution)

    def background(self) -> Tuple[float, ...]:
        """Return the floor colour: the median of the raster's outermost pixels, per channel."""
        image = self.image.reshape(self.image.shape[0], self.image.shape[1], -1)
        frame = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
        return tuple(float(value) for value in np.median(frame, axis=0))


class FloorRenderer(Protocol):
    """What the simulation needs from a renderer."""

    def render(self, pose: CameraPose) -> np.ndarray:
        """Return the camera image (H, W, 3) rgb uint8 at a camera pose."""


class FastFloorRenderer:
    """Exact projection of the flat floor: one ``cv2.warpPerspective`` of the raster."""

    def __init__(self, camera: CameraModel, floor: FloorTexture):
        self._camera = camera
        self.set_floor(floor)

    def set_floor(self, floor: FloorTexture) -> None:
        """Use a new floor raster (a randomized appearance of the same floor)."""
        self._image = floor.image
        self._pixel_to_floor = floor.pixel_to_floor()
        self._border = floor.background()

    def render(self, pose: CameraPose) -> np.ndarray:
        """Return the camera image (H, W, 3) rgb uint8 at a camera pose."""
        raster_to_image = self._camera.floor_homography(pose) @ self._pixel_to_floor
        image = cv2.warpPerspective(
            self._image, raster_to_image, (self._camera.width, self._camera.height),
            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=self._border)
        if image.ndim == 2:
            return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
        return image


def floor_visual_shape(client, floor: FloorTexture, work_dir: Path) -> int:
    """
    Create the floor's visual shape in a client: a quad mesh with UV coordinates over the raster.

    UV (0, 0) is the raster's lower-left corner and (1, 1) its upper-right one, so the raster
    used as the quad's texture lies where it belongs. The OBJ file is written to ``work_dir``.
    The simulation gives this shape to its floor body: a body without a visual shape is drawn
    by TinyRenderer from its collision shape, and a collision plane drawn at z = 0 would fight
    the quad for the depth buffer.
    """
    x_min, y_min, x_max, y_max = floor.extent()
    mesh_path = Path(work_dir) / 'floor.obj'
    mesh_path.write_text(
        f'v {x_min!r} {y_min!r} 0\nv {x_max!r} {y_min!r} 0\n'
        f'v {x_max!r} {y_max!r} 0\nv {x_min!r} {y_max!r} 0\n'
        'vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n'
        'f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n')
    return client.createVisualShape(pybullet.GEOM_MESH, fileName=str(mesh_path),
                                    rgbaColor=[1.0, 1.0, 1.0, 1.0])


class TinyFloorRenderer:
    """
    PyBullet's TinyRenderer, the floor body textured with the raster.

    ``floor_body`` must wear :func:`floor_visual_shape`; every other body in the client (the
    robot) is drawn too. ``work_dir`` holds the texture file while it loads. The floor keeps
    its looks: TinyRenderer ignores later texture changes (``changeTexture`` or a new
    ``textureUniqueId`` draw the first texture still, and PyBullet never frees a texture).
    """

    def __init__(self, client, camera: CameraModel, floor: FloorTexture, floor_body: int,
                 work_dir: Path):
        self._client = client
        self._camera = camera
        texture_path = Path(work_dir) / 'floor.png'
        if not cv2.imwrite(str(texture_path), cv2.cvtColor(floor.rgb(), cv2.COLOR_RGB2BGR)):
            raise OSError(f'cannot write the floor texture {texture_path}')
        texture = client.loadTexture(str(texture_path))
        os.remove(texture_path)
        client.changeVisualShape(floor_body, -1, textureUniqueId=texture)
        projection = list(client.computeProjectionMatrixFOV(
            math.degrees(camera.vertical_fov), camera.width / camera.height,
            TINY_NEAR_PLANE, TINY_FAR_PLANE))
        # TinyRenderer samples pixel corners, not centres: its picture would sit half a pixel
        # right of and above the camera model's (principal point ((W-1)/2, (H-1)/2)). Shift the
        # projection (column-major; entries 8 and 9 offset x and y in NDC) by half a pixel back.
        projection[8] += 1.0 / camera.width
        projection[9] += 1.0 / camera.height
        self._projection = projection

    def render(self, pose: CameraPose) -> np.ndarray:
        """Return the camera image (H, W, 3) rgb uint8 at a camera pose."""
        target = pose.centre + pose.rotation[:, 2]
        view = self._client.computeViewMatrix(pose.centre.tolist(), target.tolist(),
                                              (-pose.rotation[:, 1]).tolist())
        # shadow is sticky inside PyBullet: pass 0 on every call.
        _, _, rgba, _, _ = self._client.getCameraImage(
            self._camera.width, self._camera.height, view, self._projection, shadow=0,
            lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0,
            renderer=pybullet.ER_TINY_RENDERER, flags=pybullet.ER_NO_SEGMENTATION_MASK)
        return np.ascontiguousarray(
            np.asarray(rgba, dtype=np.uint8).reshape(self._camera.height, self._camera.width,
                                                     4)[:, :, :3])


def make_renderer(name: str, client, camera: CameraModel, floor: FloorTexture,
                  floor_body: int, work_dir: Path) -> FloorRenderer:
    """Build the renderer called ``name`` (one of :data:`RENDERERS`)."""
    if name == 'fast':
        return FastFloorRenderer(camera, floor)
    if name == 'tiny':
        return TinyFloorRenderer(client, camera, floor, floor_body, work_dir)
    raise ValueError(f'unknown renderer {name!r}; expected one of {", ".join(RENDERERS)}')
