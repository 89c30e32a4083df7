"""The SMPL skeleton: rest pose, scaling, forward kinematics."""

import numpy as np
import torch

from services.body import rotations as rot
from services.body.skeleton import (
    JOINT_NAMES,
    NUM_JOINTS,
    PARENTS,
    TEMPLATE_HEIGHT_M,
    Skeleton,
    local_from_global,
    sole_points,
)


def test_tree_is_smpl():
    assert len(JOINT_NAMES) == NUM_JOINTS == len(PARENTS) == 24
    assert JOINT_NAMES[0] == "pelvis" and JOINT_NAMES[23] == "right_hand"
    assert all(PARENTS[j] < j for j in range(1, 24))


def test_rest_pose_is_z_up_facing_x():
    skel = Skeleton(1.70)
    p = skel.rest_positions
    assert p[15, 2] > p[0, 2] > p[4, 2] > p[7, 2] > 0  # head above pelvis above knee above ankle
    assert p[1, 1] > 0 > p[2, 1]  # left hip at +y
    assert p[10, 0] > p[7, 0]  # toes ahead (+x) of the ankles
    assert p[20, 1] > 0.5 and p[21, 1] < -0.5  # T-pose arms along ±y
    assert abs(TEMPLATE_HEIGHT_M - 1.70) < 0.02


def test_scaling_with_height():
    a, b = Skeleton(1.50), Skeleton(2.00)
    assert np.allclose(b.offsets, a.offsets * (2.0 / 1.5))
    top = b.rest_positions[15, 2] + 0.07 * 2.0
    assert abs(top - 2.0) < 1e-9


def test_sole_points_on_floor_in_rest_pose():
    skel = Skeleton(1.8)
    _, gq = skel.fk(rot.identity_quat((24,)), np.array([0, 0, skel.rest_root_height]))
    pos = skel.rest_positions
    for side, (ankle, toe) in enumerate([(7, 10), (8, 11)]):
        pts = sole_points(skel, side)
        assert abs((pos[ankle] + pts["heel"])[2]) < 1e-12
        assert abs((pos[ankle] + pts["ball"])[2]) < 1e-12
        assert abs((pos[toe] + pts["toe"])[2]) < 1e-12


def test_fk_numpy_torch_and_inverse():
    skel = Skeleton(1.65)
    rng = np.random.default_rng(3)
    q = rot.quat_normalize(rng.normal(size=(7, 24, 4)))
    root = rng.normal(size=(7, 3))
    p, g = skel.fk(q, root)
    pt, gt = skel.fk(torch.tensor(q), torch.tensor(root))
    assert np.allclose(pt.numpy(), p) and np.allclose(gt.numpy(), g)
    assert np.allclose(p[:, 0], root)
    back = local_from_global(g)
    assert np.abs(rot.quat_to_matrix(back) - rot.quat_to_matrix(q)).max() < 1e-9
    # bone lengths are preserved by any pose
    for j in range(1, 24):
        assert np.allclose(np.linalg.norm(p[:, j] - p[:, PARENTS[j]], axis=-1),
                           np.linalg.norm(skel.offsets[j]))
