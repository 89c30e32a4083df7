"""What the preview draws, and the scene that draws each part as a node of its own.

part_meshes is the figure's geometry and colours, shared by both scenes: this module's
PartsScene (one pyrender node per part, poses set per frame) and services/render/mesh.py's
MeshScene (the parts merged into one mesh, posed on the CPU), which the video uses."""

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
# the grid fades into the floor between these distances (m) from the floor's centre (the
# camera's target): far lines, closer than a pixel apart, would flicker without multisampling
GRID_FADE_M = (4.0, 10.0)
# the grid's lines are translucent, which makes pyrender draw them after the opaque meshes (its
# transparent pass), so a smoothed line's soft edge blends over whatever lies under it; their
# colour is chosen to give GRID over the floor
GRID_ALPHA = 0.9


def _box(lo: np.ndarray, hi: np.ndarray) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2)
    # the vertices split per face, as pyrender's flat shading draws each face
    return trimesh.Trimesh(box.triangles.reshape(-1, 3),
                           np.arange(len(box.triangles) * 3).reshape(-1, 3), process=False)


def part_meshes(fig: Figure) -> list[tuple[str, trimesh.Trimesh, tuple[float, float, float]]]:
    """The drawn parts as (name, mesh in the part's frame, colour), in the order of their
    transforms: bones, head, feet, then per foot its arrow's shaft and tip, then the shadow
    (services/render/mesh.py part_transforms)."""
    parts = [(f"bone{i}", trimesh.creation.capsule(height=b.length, radius=b.radius,
                                                   count=[10, 10]), GROUP_COLOUR[b.group])
             for i, b in enumerate(fig.bones)]
    parts.append(("head", trimesh.creation.icosphere(subdivisions=2, radius=fig.head_radius),
                  HEAD_COLOUR))
    for k, (f, group) in enumerate(zip(fig.feet, ("left", "right"), strict=True)):
        parts.append((f"foot{k}", _box(f.lo, f.hi), GROUP_COLOUR[group]))
    shaft = trimesh.creation.cylinder(radius=ARROW_RADIUS * fig.scale, height=1.0, sections=10)
    shaft.apply_translation([0.0, 0.0, 0.5])  # z from 0 to 1: scaled to the shaft length
    cone = trimesh.creation.cone(radius=ARROW_HEAD[0] * fig.scale,
                                 height=ARROW_HEAD[1] * fig.scale, sections=12)
    for k in (0, 1):
        parts.append((f"shaft{k}", shaft.copy(), ARROW))
        parts.append((f"tip{k}", cone.copy(), ARROW))
    parts.append(("shadow", trimesh.creation.cylinder(radius=0.28 * fig.scale, height=1e-3,
                                                      sections=24), SHADOW))
    return parts


def grid_lines() -> tuple[np.ndarray, np.ndarray]:
    """The floor grid as line segments one grid step long: (V, 3) vertex positions (pairs)
    and (V, 4) RGBA colours (GRID_ALPHA translucent) that show over the floor as GRID fading
    into FLOOR with the distance from the centre, up to GRID_FADE_M[1]."""
    h = FLOOR_HALF_M
    ticks = np.arange(-h, h + 1e-9, GRID_STEP_M)
    a, b = np.meshgrid(ticks, ticks[:-1], indexing="ij")  # a line at a, a segment from b
    seg = np.stack([np.stack([a, b], -1), np.stack([a, b + GRID_STEP_M], -1)], 2)
    seg = np.concatenate([seg, seg[..., ::-1]]).reshape(-1, 2, 2)  # along y, then along x
    lo, hi = GRID_FADE_M
    # segments faded out entirely are left out: each smoothed line costs llvmpipe its setup
    seg = seg[np.linalg.norm(seg, axis=2).min(axis=1) < hi].reshape(-1, 2)
    pos = np.column_stack([seg, np.full(len(seg), 0.003)]).astype(np.float32)
    fade = np.clip((np.linalg.norm(seg, axis=1) - lo) / (hi - lo), 0.0, 1.0)[:, None]
    shown = (1 - fade) * np.asarray(GRID) + fade * np.asarray(FLOOR)
    rgb = (shown - (1 - GRID_ALPHA) * np.asarray(FLOOR)) / GRID_ALPHA
    return pos, np.column_stack([rgb, np.full(len(rgb), GRID_ALPHA)]).astype(np.float32)


def add_floor(pr: Any, scene: Any) -> Any:
    """The floor plane and its grid lines as one node of `scene` (two draw calls)."""
    h = FLOOR_HALF_M
    quad = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, -h, 0], [h, h, 0], [-h, h, 0]],
                    dtype=np.float32)
    plane = pr.Primitive(positions=quad, mode=pr.constants.GLTF.TRIANGLES,
                         material=pr.MetallicRoughnessMaterial(
                             baseColorFactor=(*FLOOR, 1.0), doubleSided=True))
    pos, rgba = grid_lines()
    # blended: without multisampling a smoothed line's coverage multiplies its alpha
    grid = pr.Primitive(positions=pos, color_0=rgba, mode=pr.constants.GLTF.LINES,
                        material=pr.MetallicRoughnessMaterial(
                            baseColorFactor=(1.0, 1.0, 1.0, 1.0), alphaMode="BLEND"))
    return scene.add(pr.Mesh([plane, grid]), pose=np.eye(4))


def floor_pose(camera: CameraPath, c: int) -> np.ndarray:
    """The floor follows the camera's target in whole grid steps, so the grid stays put."""
    floor = np.eye(4)
    floor[:2, 3] = np.round(camera.target[c, :2] / GRID_STEP_M) * GRID_STEP_M
    return floor


def shadow_pose(track: FigureTrack, k: int) -> np.ndarray:
    """The shadow disc under the pelvis, just above the floor."""
    shadow = np.eye(4)
    shadow[:2, 3] = track.bones[k, 0, :2, 3]
    shadow[2, 3] = 0.001
    return shadow


class PartsScene:
    """The humanoid as one pyrender node per part (~30 draw calls a frame): the renderer the
    preview used before services/render/mesh.py, kept as `grip bench render`'s baseline and
    as the reference the one-mesh scene is tested against."""

    def __init__(self, pyrender: Any, fig: Figure, aspect: float, yfov: float) -> None:
        self._pr = pyrender
        self.scene = pyrender.Scene(bg_color=(*BACKGROUND, 1.0), ambient_light=(1.0, 1.0, 1.0))
        self.floor = add_floor(pyrender, self.scene)
        parts = {name: (mesh, colour) for name, mesh, colour in part_meshes(fig)}
        self.shadow = self._add(*parts.pop("shadow"), smooth=False)
        self.nodes = {name: self._add(mesh, colour) for name, (mesh, colour) in parts.items()}
        self.bones = [self.nodes[f"bone{i}"] for i in range(len(fig.bones))]
        self.feet = [self.nodes["foot0"], self.nodes["foot1"]]
        self.shafts = [self.nodes["shaft0"], self.nodes["shaft1"]]
        self.tips = [self.nodes["tip0"], self.nodes["tip1"]]
        self.foot_colour = [GROUP_COLOUR["left"], GROUP_COLOUR["right"]]
        cam = pyrender.PerspectiveCamera(yfov=yfov, aspectRatio=aspect, znear=0.1, zfar=60.0)
        self.camera = self.scene.add(cam, pose=np.eye(4))

    def _add(self, mesh: trimesh.Trimesh, colour: tuple[float, float, float],
             smooth: bool = True) -> Any:
        material = self._pr.MetallicRoughnessMaterial(baseColorFactor=(*colour, 1.0))
        pm = self._pr.Mesh.from_trimesh(mesh, material=material, smooth=smooth)
        return self.scene.add(pm, pose=np.eye(4))

    def show(self, track: FigureTrack, camera: CameraPath, k: int, frame: int | None = None
             ) -> None:
        """Pose everything for row k of `track`, which is video frame `frame` (default k)."""
        sp = self.scene.set_pose
        c = k if frame is None else frame
        sp(self.camera, camera.pose(c))
        sp(self.floor, floor_pose(camera, c))
        sp(self.shadow, shadow_pose(track, k))
        for node, pose in zip(self.bones, track.bones[k], strict=True):
            sp(node, pose)
        sp(self.nodes["head"], track.head[k])
        for i in (0, 1):
            sp(self.feet[i], track.feet[k, i])
            colour = CONTACT if track.contact[k, i] else self.foot_colour[i]
            self.feet[i].mesh.primitives[0].material.baseColorFactor = (*colour, 1.0)
            drawn = bool(track.arrow[k, i])
            self.shafts[i].mesh.is_visible = self.tips[i].mesh.is_visible = drawn
            if drawn:
                sp(self.shafts[i], track.shafts[k, i])
                sp(self.tips[i], track.tips[k, i])

    def render(self, renderer: Any, flags: Any) -> np.ndarray:
        """Render this scene with `renderer` (its colour image)."""
        color, _ = renderer.render(self.scene, flags=flags)
        return color
