"""The rotation module: round trips and agreement between numpy and torch."""

import numpy as np
import pytest
import torch

from services.body import rotations as rot


@pytest.fixture
def quats() -> np.ndarray:
    return rot.quat_normalize(np.random.default_rng(0).normal(size=(200, 4)))


def _same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(rot.quat_to_matrix(a) - rot.quat_to_matrix(b)).max())


def test_matrix_round_trip(quats):
    assert _same_rotation(rot.matrix_to_quat(rot.quat_to_matrix(quats)), quats) < 1e-7


def test_axis_angle_round_trip(quats):
    aa = rot.quat_to_axis_angle(quats)
    assert np.all(np.linalg.norm(aa, axis=-1) <= np.pi + 1e-9)
    assert _same_rotation(rot.axis_angle_to_quat(aa), quats) < 1e-7
    assert np.allclose(rot.axis_angle_to_quat(np.zeros(3)), [1, 0, 0, 0])


def test_6d_round_trip_and_projection(quats):
    assert _same_rotation(rot.sixd_to_quat(rot.quat_to_6d(quats)), quats) < 1e-7
    m = rot.sixd_to_matrix(np.random.default_rng(1).normal(size=(50, 6)))
    eye = np.einsum("nij,nkj->nik", m, m)
    assert np.allclose(eye, np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(m), 1.0)


def test_euler_xyz_is_intrinsic_product(quats):
    e = rot.quat_to_euler_xyz(quats)
    assert _same_rotation(rot.euler_xyz_to_quat(e), quats) < 1e-7
    a, b, c = 0.3, -0.5, 1.1
    rx = rot.quat_to_matrix(rot.axis_angle_to_quat(np.array([a, 0, 0])))
    ry = rot.quat_to_matrix(rot.axis_angle_to_quat(np.array([0, b, 0])))
    rz = rot.quat_to_matrix(rot.axis_angle_to_quat(np.array([0, 0, c])))
    assert np.allclose(rot.quat_to_matrix(rot.euler_xyz_to_quat(np.array([a, b, c]))),
                       rx @ ry @ rz)


def test_apply_and_mul_agree_with_matrices(quats):
    v = np.random.default_rng(2).normal(size=(200, 3))
    m = rot.quat_to_matrix(quats)
    assert np.allclose(rot.quat_apply(quats, v), np.einsum("nij,nj->ni", m, v))
    q2 = quats[::-1]
    assert np.allclose(rot.quat_to_matrix(rot.quat_mul(quats, q2)), m @ m[::-1])


def test_geodesic_and_slerp(quats):
    a, b = quats[:100], quats[100:]
    d = rot.quat_geodesic(a, b)
    mid = rot.quat_slerp(a, b, 0.5)
    assert np.allclose(rot.quat_geodesic(a, mid), d / 2, atol=1e-6)
    assert np.allclose(rot.quat_geodesic(a, rot.quat_slerp(a, b, 0.0)), 0, atol=1e-6)


def test_heading_removes_yaw_only():
    yaw = np.linspace(-3, 3, 13)
    q = rot.quat_mul(rot.quat_about_z(yaw), rot.axis_angle_to_quat(np.array([0.2, 0.1, 0])))
    assert np.allclose(np.cos(rot.heading_angle(q) - yaw), 1.0, atol=1e-2)


@pytest.mark.parametrize("fn", [rot.quat_to_matrix, rot.quat_to_6d, rot.quat_to_axis_angle,
                                rot.quat_to_euler_xyz, rot.quat_normalize])
def test_torch_matches_numpy(quats, fn):
    out_np = fn(quats)
    out_t = fn(torch.tensor(quats))
    assert isinstance(out_t, torch.Tensor)
    assert np.allclose(out_t.numpy(), out_np, atol=1e-9)


def test_torch_is_differentiable():
    d6 = torch.randn(10, 6, dtype=torch.float64, requires_grad=True)
    rot.sixd_to_quat(d6).sum().backward()
    assert d6.grad is not None and torch.isfinite(d6.grad).all()


def test_quat_between_takes_a_onto_b_by_the_smallest_angle():
    rng = np.random.default_rng(3)
    edge = [([0, 0, 1.0], [0, 0, -2.0]), ([1.0, 0, 0], [-1.0, 0, 0]), ([0, 2.0, 0], [0, 1.0, 0])]
    for a, b in list(rng.normal(size=(20, 2, 3))) + [np.array(e) for e in edge]:
        q = rot.quat_between(a, b)
        np.testing.assert_allclose(rot.quat_apply(q, a / np.linalg.norm(a)), b / np.linalg.norm(b),
                                   atol=1e-9)
        cos = a @ b / np.linalg.norm(a) / np.linalg.norm(b)
        assert rot.quat_angle(q) == pytest.approx(np.arccos(np.clip(cos, -1, 1)), abs=1e-7)
