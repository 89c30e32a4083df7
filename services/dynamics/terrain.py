"""The ground the humanoid stands on: a flat plane at z = 0 or a height field, and its height map.

A height-field `Terrain` is a grid of absolute heights `heights[iy, ix]` (m) over the rectangle
centre ± half_extent: row iy runs along y from −y to +y, column ix along x from −x to +x, so the
grid node (iy, ix) sits at x = cx − hx + 2 hx · ix / (nx − 1), y = cy − hy + 2 hy · iy / (ny − 1).
In MuJoCo it is an `hfield` geom named `humanoid.FLOOR_GEOM` (the name the plane has), with the
same friction and collision bits as the plane; its data are written into `model.hfield_data`
after compiling (MuJoCo's surface height = geom z + data · elevation).

`height_map` samples the terrain by bilinear interpolation of the grid (no ray casting) on a
25 × 25 grid of 1.5 m × 1.5 m centred on the humanoid and turned with its heading; the values
are absolute terrain heights, so flat ground gives exactly zeros. Outside the grid the edge
heights continue. MuJoCo triangulates each grid cell, so inside a non-planar cell its surface
and the bilinear value differ slightly; on grid nodes and on planar patches they agree.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

from services.body.humanoid import FLOOR_FRICTION, FLOOR_GEOM

MAP_SIZE = 25  # samples per side of the height map
MAP_EXTENT_M = 1.5  # side length of the height map, m
MAP_DIM = MAP_SIZE * MAP_SIZE
HFIELD_NAME = "terrain"
HFIELD_BASE_M = 0.5  # depth of the hfield's solid base below its lowest point, m

# Height-map sample offsets in the heading frame: [i, j] is forward u_i, left v_j.
_TICKS = np.linspace(-0.5 * MAP_EXTENT_M, 0.5 * MAP_EXTENT_M, MAP_SIZE)
MAP_U, MAP_V = np.meshgrid(_TICKS, _TICKS, indexing="ij")


@dataclass(frozen=True, eq=False)
class Terrain:
    """Flat ground (heights None) or a height field; see the module docstring for the grid."""

    heights: np.ndarray | None = None
    half_extent: tuple[float, float] = (10.0, 10.0)
    center: tuple[float, float] = (0.0, 0.0)
    _h: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        hx, hy = (float(v) for v in self.half_extent)
        if not (math.isfinite(hx) and math.isfinite(hy) and hx > 0 and hy > 0):
            raise ValueError(f"half_extent={self.half_extent} must be two positive lengths (m)")
        if not all(math.isfinite(float(c)) for c in self.center) or len(self.center) != 2:
            raise ValueError(f"center={self.center} must be two finite coordinates (m)")
        if self.heights is None:
            object.__setattr__(self, "_h", np.zeros((2, 2)))
            return
        h = np.array(self.heights, dtype=np.float64)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"heights has shape {h.shape}; expected (ny, nx) with ny, nx >= 2")
        if not np.isfinite(h).all():
            raise ValueError("heights contains NaN or infinite values")
        h.setflags(write=False)
        object.__setattr__(self, "heights", h)
        object.__setattr__(self, "_h", h)

    # -- constructors --------------------------------------------------------------------------

    @classmethod
    def flat(cls) -> Terrain:
        """The plane z = 0."""
        return cls()

    @classmethod
    def slope(cls, grade_x: float, grade_y: float = 0.0, *, half_extent: float = 10.0,
              resolution_m: float = 0.1, offset_m: float = 0.0) -> Terrain:
        """A planar incline z = offset + grade_x · x + grade_y · y over ± half_extent."""
        n = int(round(2.0 * half_extent / resolution_m)) + 1
        if n < 2:
            raise ValueError(f"resolution_m={resolution_m} is too coarse for {half_extent} m")
        x = np.linspace(-half_extent, half_extent, n)
        h = offset_m + grade_x * x[None, :] + grade_y * x[:, None]
        return cls(h, (half_extent, half_extent))

    @classmethod
    def rough(cls, rng: np.random.Generator, amplitude_m: float = 0.03, wavelength_m: float = 1.0,
              *, half_extent: float = 10.0, resolution_m: float = 0.1, waves: int = 8) -> Terrain:
        """Smooth random bumps: a sum of `waves` random plane waves, peak |z| ≤ amplitude_m."""
        n = int(round(2.0 * half_extent / resolution_m)) + 1
        x = np.linspace(-half_extent, half_extent, n)
        X, Y = np.meshgrid(x, x, indexing="xy")
        h = np.zeros_like(X)
        for _ in range(waves):
            ang = rng.uniform(0.0, 2.0 * np.pi)
            k = 2.0 * np.pi / (wavelength_m * rng.uniform(0.5, 2.0))
            h += np.sin(k * (np.cos(ang) * X + np.sin(ang) * Y) + rng.uniform(0.0, 2.0 * np.pi))
        peak = np.abs(h).max()
        return cls(h * (amplitude_m / peak if peak > 0 else 0.0), (half_extent, half_extent))

    # -- queries -------------------------------------------------------------------------------

    @property
    def is_flat(self) -> bool:
        return self.heights is None

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of the grid."""
        return self._h.shape  # type: ignore[return-value]

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height (…) at world points xy (…, 2), bilinear in the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"xy has shape {xy.shape}; expected (..., 2)")
        if self.heights is None:
            return np.zeros(xy.shape[:-1])
        h = self._h
        ny, nx = h.shape
        hx, hy = self.half_extent
        fx = (xy[..., 0] - self.center[0] + hx) * ((nx - 1) / (2.0 * hx))
        fy = (xy[..., 1] - self.center[1] + hy) * ((ny - 1) / (2.0 * hy))
        fx = np.clip(fx, 0.0, nx - 1.0)
        fy = np.clip(fy, 0.0, ny - 1.0)
        ix = np.minimum(fx.astype(np.int64), nx - 2)
        iy = np.minimum(fy.astype(np.int64), ny - 2)
        tx, ty = fx - ix, fy - iy
        h00, h01 = h[iy, ix], h[iy, ix + 1]
        h10, h11 = h[iy + 1, ix], h[iy + 1, ix + 1]
        return (1 - ty) * ((1 - tx) * h00 + tx * h01) + ty * ((1 - tx) * h10 + tx * h11)

    # -- MuJoCo --------------------------------------------------------------------------------

    def _levels(self) -> tuple[float, float]:
        """(lowest height, elevation range) of the grid; the range is kept above zero."""
        lo, hi = float(self._h.min()), float(self._h.max())
        return lo, max(hi - lo, 1e-6)

    def add_to_mjcf(self, xml: str) -> str:
        """The MJCF `xml` (built with floor=False when a height field) with this ground added."""
        root = ET.fromstring(xml)
        world = root.find("worldbody")
        if world is None:
            raise ValueError("the MJCF has no <worldbody>")
        if any(g.get("name") == FLOOR_GEOM for g in root.iter("geom")):
            if self.heights is None:
                return xml
            raise ValueError(f"the MJCF already has a {FLOOR_GEOM!r} geom; build it with "
                             "floor=False to place a height field")
        common = {"name": FLOOR_GEOM, "contype": "1", "conaffinity": "0", "condim": "3",
                  "friction": " ".join(f"{v:.10g}" for v in FLOOR_FRICTION),
                  "rgba": "0.8 0.8 0.8 1"}
        if self.heights is None:
            geom = ET.Element("geom", type="plane", size="0 0 0.05", **common)
        else:
            asset = root.find("asset")
            if asset is None:
                asset = ET.Element("asset")
                root.insert(list(root).index(world), asset)
            ny, nx = self._h.shape
            lo, elev = self._levels()
            ET.SubElement(asset, "hfield", name=HFIELD_NAME, nrow=str(ny), ncol=str(nx),
                          size=f"{self.half_extent[0]:.10g} {self.half_extent[1]:.10g} "
                               f"{elev:.10g} {HFIELD_BASE_M:.10g}")
            geom = ET.Element("geom", type="hfield", hfield=HFIELD_NAME,
                              pos=f"{self.center[0]:.10g} {self.center[1]:.10g} {lo:.10g}",
                              **common)
        lights = [i for i, el in enumerate(world) if el.tag == "light"]
        world.insert(lights[-1] + 1 if lights else 0, geom)
        return ET.tostring(root, encoding="unicode") + "\n"

    def write_hfield(self, model: mujoco.MjModel) -> None:
        """Copy the grid into the compiled model's hfield data (no-op for flat ground)."""
        if self.heights is None:
            return
        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, HFIELD_NAME)
        if hid < 0:
            raise ValueError(f"the model has no hfield named {HFIELD_NAME!r}")
        ny, nx = self._h.shape
        if (int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])) != (ny, nx):
            raise ValueError(f"model hfield is {model.hfield_nrow[hid]}×{model.hfield_ncol[hid]}, "
                             f"terrain grid is {ny}×{nx}")
        lo, elev = self._levels()
        adr = int(model.hfield_adr[hid])
        model.hfield_data[adr:adr + ny * nx] = ((self._h - lo) / elev).ravel()

    def compile(self, xml: str) -> mujoco.MjModel:
        """Compile `xml` with this ground placed in it."""
        model = mujoco.MjModel.from_xml_string(self.add_to_mjcf(xml))
        self.write_hfield(model)
        return model


def map_points(xy: np.ndarray, yaw: float) -> np.ndarray:
    """World xy (25, 25, 2) of the height-map samples around `xy`, turned by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.empty((MAP_SIZE, MAP_SIZE, 2))
    out[..., 0] = xy[0] + c * MAP_U - s * MAP_V
    out[..., 1] = xy[1] + s * MAP_U + c * MAP_V
    return out


def height_map(terrain: Terrain, xy: np.ndarray, yaw: float) -> np.ndarray:
    """Absolute terrain heights (25, 25) on the 1.5 m grid around `xy` in the heading frame.

    Entry [i, j] lies u_i ahead and v_j to the left (u, v from −0.75 to 0.75 m); zeros on flat
    ground.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape != (2,) or not np.isfinite(xy).all() or not math.isfinite(yaw):
        raise ValueError(f"height_map needs a finite xy (2,) and yaw, got {xy!r}, {yaw!r}")
    if terrain.is_flat:
        return np.zeros((MAP_SIZE, MAP_SIZE))
    return terrain.height_at(map_points(xy, yaw))
