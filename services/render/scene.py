"""The pyrender scene of the preview: built once per video (meshes uploaded once), then only
node poses, the feet's colours and the arrows' visibility change from frame to frame."""

from __future__ import annotations

from typing import Any

import numpy as np
import trimesh

from services.render.camera import CameraPath
from services.render.figure import ARROW_HEAD, ARROW_RADIUS, Figure, FigureTrack

# colours (RGB 0–1); the flat shader writes them as they are (no lighting, no gamma)
BACKGROUND = (0.93, 0.94, 0.96)
FLOOR = (0.80, 0.815, 0.83)
GRID = (0.62, 0.645, 0.68)
SHADOW = (0.66, 0.675, 0.70)
GROUP_COLOUR = {"left": (0.86, 0.30, 0.28), "right": (0.25, 0.66, 0.34),
                "trunk": (0.90, 0.66, 0.40)}  # gait-lab convention: left red, right green
CONTACT = (1.0, 0.85, 0.05)  # a foot on the ground
ARROW = (0.36, 0.20, 0.85)
HEAD_COLOUR = GROUP_COLOUR["trunk"]
FLOOR_HALF_M = 20
GRID_STEP_M = 1.0
AMBIENT = 0.55  # baked shading: ambient + (1 − ambient)·max(0, n·l)
LIGHT_FACING = np.array([0.85, 0.30, 0.45])  # parts rolled to face the camera (+x toward it)
LIGHT_FOOT = np.array([0.35, 0.45, 0.82])  # feet, in the ankle frame (from above and inside)


def baked(mesh: trimesh.Trimesh, light: np.ndarray) -> trimesh.Trimesh:
    """`mesh` with grey vertex colours from a light in its own frame (flat-shader lighting)."""
    light = light / np.linalg.norm(light)
    shade = AMBIENT + (1.0 - AMBIENT) * np.clip(mesh.vertex_normals @ light, 0.0, 1.0)
    grey = np.round(255 * shade).astype(np.uint8)
    mesh.visual.vertex_colors = np.column_stack([grey, grey, grey, np.full_like(grey, 255)])
    return mesh


def _box(lo: np.ndarray, hi: np.ndarray) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2)
    # per-face normals: split the vertices so each face keeps its own shade
    return trimesh.Trimesh(box.triangles.reshape(-1, 3),
                           np.arange(len(box.triangles) * 3).reshape(-1, 3), process=False)


class PreviewScene:
    """Floor grid, humanoid, feet, GRF arrows and the camera, as pyrender nodes."""

    def __init__(self, pyrender: Any, fig: Figure, aspect: float, yfov: float) -> None:
        self._pr = pyrender
        self.scene = pyrender.Scene(bg_color=(*BACKGROUND, 1.0), ambient_light=(1.0, 1.0, 1.0))
        self.floor = self._add_floor()
        self.shadow = self._add(trimesh.creation.cylinder(radius=0.28 * fig.scale, height=1e-3,
                                                          sections=24), SHADOW, smooth=False)
        self.bones = [self._add(baked(trimesh.creation.capsule(height=b.length, radius=b.radius,
                                                               count=[10, 10]), LIGHT_FACING),
                                GROUP_COLOUR[b.group]) for b in fig.bones]
        self.head = self._add(baked(trimesh.creation.icosphere(subdivisions=2,
                                                               radius=fig.head_radius),
                                    LIGHT_FACING), HEAD_COLOUR)
        self.foot_colour = [GROUP_COLOUR["left"], GROUP_COLOUR["right"]]
        self.feet = [self._add(baked(_box(f.lo, f.hi), LIGHT_FOOT), c)
                     for f, c in zip(fig.feet, self.foot_colour, strict=True)]
        shaft = trimesh.creation.cylinder(radius=ARROW_RADIUS * fig.scale, height=1.0,
                                          sections=10)
        shaft.apply_translation([0.0, 0.0, 0.5])  # z from 0 to 1: scaled to the shaft length
        cone = trimesh.creation.cone(radius=ARROW_HEAD[0] * fig.scale,
                                     height=ARROW_HEAD[1] * fig.scale, sections=12)
        self.shafts = [self._add(baked(shaft.copy(), LIGHT_FACING), ARROW) for _ in range(2)]
        self.tips = [self._add(baked(cone.copy(), LIGHT_FACING), ARROW) for _ in range(2)]
        cam = pyrender.PerspectiveCamera(yfov=yfov, aspectRatio=aspect, znear=0.1, zfar=60.0)
        self.camera = self.scene.add(cam, pose=np.eye(4))

    def _add(self, mesh: trimesh.Trimesh, colour: tuple[float, float, float],
             smooth: bool = True) -> Any:
        material = self._pr.MetallicRoughnessMaterial(baseColorFactor=(*colour, 1.0))
        pm = self._pr.Mesh.from_trimesh(mesh, material=material, smooth=smooth)
        return self.scene.add(pm, pose=np.eye(4))

    def _add_floor(self) -> Any:
        pr = self._pr
        h = FLOOR_HALF_M
        quad = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, -h, 0], [h, h, 0], [-h, h, 0]],
                        dtype=np.float32)
        ticks = np.arange(-h, h + 1e-9, GRID_STEP_M)
        lines = []
        for t in ticks:
            lines += [[t, -h, 0.003], [t, h, 0.003], [-h, t, 0.003], [h, t, 0.003]]
        plane = pr.Primitive(positions=quad, mode=pr.constants.GLTF.TRIANGLES,
                             material=pr.MetallicRoughnessMaterial(
                                 baseColorFactor=(*FLOOR, 1.0), doubleSided=True))
        grid = pr.Primitive(positions=np.array(lines, dtype=np.float32),
                            mode=pr.constants.GLTF.LINES,
                            material=pr.MetallicRoughnessMaterial(baseColorFactor=(*GRID, 1.0)))
        return self.scene.add(pr.Mesh([plane, grid]), pose=np.eye(4))

    def show(self, track: FigureTrack, camera: CameraPath, k: int, frame: int | None = None
             ) -> None:
        """Pose everything for row k of `track`, which is video frame `frame` (default k)."""
        sp = self.scene.set_pose
        c = k if frame is None else frame
        sp(self.camera, camera.pose(c))
        floor = np.eye(4)
        floor[:2, 3] = np.round(camera.target[c, :2] / GRID_STEP_M) * GRID_STEP_M
        sp(self.floor, floor)
        shadow = np.eye(4)
        shadow[:2, 3] = track.bones[k, 0, :2, 3]  # under the pelvis
        shadow[2, 3] = 0.001
        sp(self.shadow, shadow)
        for node, pose in zip(self.bones, track.bones[k], strict=True):
            sp(node, pose)
        sp(self.head, track.head[k])
        for i in (0, 1):
            sp(self.feet[i], track.feet[k, i])
            colour = CONTACT if track.contact[k, i] else self.foot_colour[i]
            self.feet[i].mesh.primitives[0].material.baseColorFactor = (*colour, 1.0)
            drawn = bool(track.arrow[k, i])
            self.shafts[i].mesh.is_visible = self.tips[i].mesh.is_visible = drawn
            if drawn:
                sp(self.shafts[i], track.shafts[k, i])
                sp(self.tips[i], track.tips[k, i])
