"""A session processed in windows (bounded memory) gives what processing it whole gives: the
window layout tiles the frames, the LSTMs run in chunks with their state carried, each
window's reference, contact plan and balanced centre-of-mass path equal the whole session's
away from the window's ends, and the rollout, fall recoveries across window edges included,
is the single-window rollout's to float precision on the PD base.

(On the QP base any difference, 1e-12 in the reference as much as a window edge, grows through
the contacts into a different but equally valid simulation, so there the pieces are compared:
the plan and paths per window, and the controller's contact history kept across the switch.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from services.dynamics.amp import Discriminator
from services.dynamics.contact_plan import build_plan
from services.dynamics.env import OBS_DIM
from services.dynamics.policy import ActorCritic
from services.dynamics.reference import Reference
from services.dynamics.rollout import (
    DynamicsNet,
    _Driver,
    rollout,
    rollout_windows,
    shipped_dynamics,
)
from services.dynamics.windows import Span, Window, reference_windows, session_windows, spans
from services.motion.procedural import generate_motion
from services.result import FRAME_FIELDS

LAYOUT = (150, 70)  # window, margin (frames): a 8 s walk in 3 windows


@pytest.fixture(scope="module")
def walk() -> Reference:
    return Reference.from_motion(generate_motion(5, 8.0), name="walk")


def test_the_recorder_keeps_the_result_contract() -> None:
    from services.dynamics.rollout import FRAME_SHAPES

    assert tuple(FRAME_SHAPES) == FRAME_FIELDS


def test_the_layout_tiles_the_frames_with_margins() -> None:
    lay = spans(950, 300, 60)  # the 50-frame remainder, under the margin, joins the last
    assert [(s.start, s.stop) for s in lay] == [(0, 300), (300, 600), (600, 950)]
    assert [(s.lo, s.hi) for s in lay] == [(0, 360), (240, 660), (540, 950)]
    assert len(spans(1000, 300, 60)) == 4
    assert spans(3600) == [Span(0, 0, 3600, 3600)]  # a minute: one window, as before
    with pytest.raises(ValueError, match="positive window"):
        spans(100, 0, 10)


def test_chunked_kinematics_equals_one_pass() -> None:
    from services.kinematics.features import NUM_INPUTS
    from services.kinematics.infer import run_outputs, shipped_model

    model = shipped_model()
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 0.5, (400, NUM_INPUTS)).astype(np.float32)
    whole = run_outputs(model, x, chunk=400)
    assert np.abs(run_outputs(model, x, chunk=97) - whole).max() < 1e-5
    import torch

    from services.kinematics.infer import stack_outputs

    with torch.no_grad():  # one pass of the network's own forward
        one = stack_outputs(model(torch.from_numpy(x)[None]))[0].numpy()
    assert np.abs(whole - one).max() < 1e-5


def test_features_in_chunks_are_the_features(synth_dir: Path) -> None:
    from services.kinematics.features import session_features
    from services.sensors.format import read_session

    s = read_session(sorted(synth_dir.glob("seq_*.npz"))[2])
    for masked in (False, True):
        assert np.array_equal(session_features(s, masked, chunk=77), session_features(s, masked))


def test_session_windows_are_slices_of_the_whole_reference(synth_dir: Path) -> None:
    from services.kinematics.infer import estimate, estimate_stream
    from services.sensors.format import read_session

    s = read_session(sorted(synth_dir.glob("seq_*.npz"))[0])
    whole = Reference.from_estimate(estimate(s), s, with_truth=False)
    for w in session_windows(estimate_stream(s), s, spans(s.num_frames, 120, 60)):
        k = slice(w.span.lo, w.span.hi)
        assert np.array_equal(w.ref.joint_rel, whole.joint_rel[k])
        assert np.array_equal(w.ref.local_quat, whole.local_quat[k])
        assert np.array_equal(w.ref.key_vel, whole.key_vel[k])
        assert np.array_equal(w.ref.sensors, whole.sensors[k])
        assert np.array_equal(w.ref.insole_grf, whole.insole_grf[k])
        # the window's integrated path continues the whole one's
        assert np.abs(w.ref.est_root_pos - whole.est_root_pos[k]).max() < 1e-12


def test_plan_and_balanced_path_per_window_equal_the_whole_away_from_its_ends(walk):
    T = walk.num_frames
    net = shipped_dynamics(base="qp")
    whole_plan = build_plan(walk)
    whole = _Driver(Window(Span(0, 0, T, T), walk), net, None)
    drive = None
    for w in reference_windows(walk, spans(T, 160, 160)):  # 2.7 s margins
        plan = build_plan(w.ref)
        s = w.span
        core, full = slice(s.start - s.lo, s.stop - s.lo), slice(s.start, s.stop)
        for name in ("root_pos", "root_acc", "hinge_pos", "foot_pos", "foot_quat", "stance"):
            got = getattr(plan, name)[core].astype(float)
            want = getattr(whole_plan, name)[full]
            if name == "foot_quat":  # q and −q are one rotation
                want = want * np.sign((got * want).sum(axis=-1, keepdims=True) + 1e-300)
            diff = np.abs(got - want)
            assert diff.max() < 1e-7, name
        if drive is None:
            drive = _Driver(w, net, None)
        else:
            held = drive.wbc.footholds.shift.copy() + 0.01
            drive.wbc.footholds.shift = held.copy()
            drive.wbc._supported = {0}
            drive.use(w)
            # the controller's contact and foothold history carries on across the switch
            assert np.array_equal(drive.wbc.footholds.shift, held)
            assert drive.wbc._supported == {0}
        com = drive.wbc._com_plan[core]
        # the path solve reaches furthest: 3 µm at 2.7 s margins, 1e-8 m at 5 s
        assert np.abs(com - whole.wbc._com_plan[full]).max() < 1e-5


@pytest.mark.parametrize("fall", [140, 230])  # the recovery rewrites frames of the window before
def test_a_windowed_rollout_is_the_single_window_rollout(walk, fall):
    torch.manual_seed(0)
    net = DynamicsNet(ActorCritic(OBS_DIM, 69, hidden=(32,)), Discriminator(hidden=(16,)),
                      zero_residual=True)
    lay = spans(walk.num_frames, *LAYOUT)
    assert len(lay) == 3
    one = rollout(walk, net, force_fall_at=fall)
    win = rollout(walk, net, force_fall_at=fall, layout=lay)
    assert one["source"][fall] == 1 and one["source"][fall - 59 : fall + 1].all()
    for k in FRAME_FIELDS:
        assert np.allclose(win[k], one[k], rtol=1e-5, atol=1e-5), k
    assert np.array_equal(win["source"], one["source"])


def test_the_sink_gets_each_frame_once_in_order(walk):
    torch.manual_seed(0)
    net = DynamicsNet(ActorCritic(OBS_DIM, 69, hidden=(32,)), Discriminator(hidden=(16,)),
                      zero_residual=True)
    T = walk.num_frames
    seen: list[tuple[int, int]] = []

    def sink(start: int, chunk: dict[str, np.ndarray]) -> None:
        assert set(chunk) == set(FRAME_FIELDS)
        assert all(v.dtype == np.float32 for v in chunk.values())
        seen.append((start, start + chunk["root_pos"].shape[0]))

    out = rollout_windows(reference_windows(walk, spans(T, *LAYOUT)), T, net, sink)
    assert seen[0][0] == 0 and seen[-1][1] == T
    assert all(a[1] == b[0] for a, b in zip(seen[:-1], seen[1:], strict=True))
    assert float(out["fps"]) == 60.0
    bad = [Window(Span(0, 0, 100, 100), walk), Window(Span(100, 100, T, T), walk)]
    with pytest.raises(ValueError, match="keeps fewer than the 60 frames"):
        rollout_windows(bad, T, net, sink)


def test_a_spilled_rollout_is_the_collected_one(walk):
    """The pipeline's sink, a ResultSpill over a kinematic baseline, ends with what Collect
    filling that baseline in memory does (the frames overwritten, the untouched kept)."""
    from services.dynamics.rollout import Collect
    from services.result.spill import ResultSpill

    torch.manual_seed(0)
    net = DynamicsNet(ActorCritic(OBS_DIM, 69, hidden=(32,)), Discriminator(hidden=(16,)),
                      zero_residual=True)
    T = walk.num_frames
    base = {"root_pos": np.full((T, 3), 2.0, np.float32),
            "contact": np.ones((T, 2), np.float32)}
    spill = ResultSpill(T)
    spill(0, base)
    collected = Collect(T, {k: v.copy() for k, v in base.items()})
    for sink in (spill, collected):
        rollout_windows(reference_windows(walk, spans(T, *LAYOUT)), T, net, sink)
    got = spill.arrays()
    assert set(got) == set(FRAME_FIELDS)
    for k in FRAME_FIELDS:
        assert np.array_equal(got[k], collected.a[k]), k


def test_a_spilled_estimate_is_the_estimate(synth_dir: Path) -> None:
    from services.kinematics.infer import FrameSpill, estimate_stream
    from services.sensors.format import read_session

    s = read_session(sorted(synth_dir.glob("seq_*.npz"))[1])
    held, spilled = estimate_stream(s), estimate_stream(s, spill=True)
    assert isinstance(spilled.outputs, FrameSpill)
    assert np.array_equal(spilled.outputs[:], held.outputs)
    assert np.array_equal(spilled.key_vel, held.key_vel)
    a, b = held.frames(slice(100, 250)), spilled.frames(slice(100, 250))
    assert np.array_equal(a.local_quat, b.local_quat) and np.array_equal(a.joint_rel, b.joint_rel)
    spill = FrameSpill(10, 3)
    spill[2:5] = np.ones((3, 3))
    assert spill[0:6].sum() == 9.0 and spill[4:4].shape == (0, 3)
    with pytest.raises(ValueError, match="rows for frames"):
        spill[0:2] = np.ones((3, 3))
