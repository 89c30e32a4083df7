"""com_path._project: all frames' nearest points of their support hulls at once, against
scipy's convex hull (qhull) and a per-edge projection, one frame at a time."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from services.dynamics.com_path import _project


def _nearest_on_hull(point: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """The point itself inside the hull, else the nearest point of its boundary."""
    hull = ConvexHull(poly)
    if np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= 1e-12):
        return point
    best, best_d = point, np.inf
    for i, j in hull.simplices:
        a, e = poly[i], poly[j] - poly[i]
        u = np.clip((point - a) @ e / (e @ e), 0.0, 1.0)
        q = a + u * e
        d = float(((q - point) ** 2).sum())
        if d < best_d:
            best, best_d = q, d
    return best


@pytest.mark.parametrize("k", [4, 8])
def test_project_gives_each_frames_nearest_hull_point(k):
    rng = np.random.default_rng(k)
    polys = rng.normal(size=(300, k, 2))
    points = 1.5 * rng.normal(size=(300, 2))
    out = _project(points, polys)
    want = np.array([_nearest_on_hull(p, poly) for p, poly in zip(points, polys, strict=True)])
    assert np.allclose(out, want, rtol=0.0, atol=1e-12)
    inside = (out == points).all(axis=1)
    assert 0 < inside.sum() < len(points)  # both cases were tested


def test_project_with_collinear_and_repeated_vertices():
    # two soles side by side: the heels and toes on common lines, one corner given twice
    left = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1]])
    right = left + [0.4, 0.0]
    poly = np.vstack([left, right[:3], right[2:3]])
    points = np.array([[0.3, -0.2], [0.3, 0.3], [-0.1, 0.05], [0.7, 0.05], [0.3, 0.05],
                       [0.7, 0.2], [-0.1, -0.1]])
    out = _project(points, np.repeat(poly[None], len(points), axis=0))
    want = [[0.3, 0.0], [0.3, 0.1], [0.0, 0.05], [0.6, 0.05], [0.3, 0.05], [0.6, 0.1],
            [0.0, 0.0]]
    assert np.allclose(out, want, rtol=0.0, atol=1e-12)
