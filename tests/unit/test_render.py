"""The preview video: an MP4 of the right format, read back, whose pixels show the humanoid,
the contact highlight, the recovery tint, the GRF arrows and a camera that follows."""

from __future__ import annotations

import os
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from services.render import render_video
from services.render.encode import probe
from services.render.result import render_input
from services.render.scene import ARROW, CONTACT
from services.render.synthetic import walking_result

SECONDS = 6.0
RECOVERED = (2.0, 3.0)  # s flagged as fall recovery
NO_CONTACT = (4.0, 4.5)  # s with both feet's contact cleared
W, H = 640, 360


@pytest.fixture(scope="module")
def result() -> dict[str, np.ndarray]:
    arrays = walking_result(SECONDS, recovered=RECOVERED)
    a, b = (int(t * 60) for t in NO_CONTACT)
    arrays["contact"][a:b] = 0.0
    return arrays


@pytest.fixture(scope="module")
def video(result: dict[str, np.ndarray], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("render") / "preview.mp4"
    info = render_video(result, out, seconds=None)
    assert info.frames == int(SECONDS * 30) and out.stat().st_size == info.size_bytes
    return out


@pytest.fixture(scope="module")
def decoded(video: Path) -> np.ndarray:
    gen = imageio_ffmpeg.read_frames(str(video))
    meta = next(gen)
    assert tuple(meta["size"]) == (W, H)
    return np.stack([np.frombuffer(f, np.uint8).reshape(H, W, 3) for f in gen])


def _frame(decoded: np.ndarray, t: float) -> np.ndarray:
    return decoded[int(round(t * 30))].astype(np.int16)


def _body_mask(frame: np.ndarray) -> np.ndarray:
    """Saturated pixels (the humanoid, feet and arrows; floor, grid and sky are grey), with
    the overlay bands at the top and bottom left out."""
    sat = frame.max(axis=-1) - frame.min(axis=-1) > 60
    sat[:40] = False
    sat[-40:] = False
    return sat


def _near(frame: np.ndarray, colour: tuple[float, float, float], tol: int = 45) -> int:
    target = np.round(255 * np.asarray(colour)).astype(np.int16)
    return int((np.abs(frame - target).max(axis=-1) < tol).sum())


def test_the_mp4_is_h264_yuv420p_faststart_640x360_30fps(video: Path) -> None:
    p = probe(video)
    assert (p.codec, p.pix_fmt, p.width, p.height) == ("h264", "yuv420p", W, H)
    assert p.fps == pytest.approx(30.0) and p.frames == int(SECONDS * 30)
    assert p.duration_s == pytest.approx(SECONDS, abs=0.05)
    assert p.faststart  # moov before mdat: plays while it downloads


def test_the_first_n_seconds(result: dict[str, np.ndarray], tmp_path: Path) -> None:
    out = tmp_path / "short.mp4"
    info = render_video(result, out, seconds=2.0)
    assert info.frames == 60 and probe(out).frames == 60
    longer = render_video(result, tmp_path / "capped.mp4", seconds=600.0)  # capped at the end
    assert longer.frames == int(SECONDS * 30)


def test_the_humanoid_is_drawn_and_the_camera_follows_it(result: dict[str, np.ndarray],
                                                         decoded: np.ndarray) -> None:
    walked = np.linalg.norm(result["root_pos"][-1, :2] - result["root_pos"][0, :2])
    assert walked > 4.0  # metres: the subject crosses many grid cells
    for t in (0.3, 1.5, 3.5, 5.8):
        mask = _body_mask(_frame(decoded, t))
        assert 1500 < mask.sum() < 0.25 * W * H, (t, mask.sum())
        ys, xs = np.nonzero(mask)
        assert abs(xs.mean() - W / 2) < 0.12 * W, (t, xs.mean())  # near the centre
        assert abs(ys.mean() - H / 2) < 0.2 * H, (t, ys.mean())
    blank = _body_mask(np.full((H, W, 3), 200, np.int16))
    assert blank.sum() == 0


def test_recovered_frames_are_tinted(decoded: np.ndarray) -> None:
    sky = (slice(45, 90), slice(200, 440))  # background above the subject, below the overlay
    warmth = {t: float((_frame(decoded, t)[sky][..., 0] - _frame(decoded, t)[sky][..., 2]).mean())
              for t in (1.5, 2.5, 3.5)}
    assert warmth[2.5] > warmth[1.5] + 30 and warmth[2.5] > warmth[3.5] + 30, warmth


def test_a_foot_in_contact_shows_the_highlight(result: dict[str, np.ndarray],
                                               decoded: np.ndarray) -> None:
    for t in (1.0, 1.5, 3.5, 5.0):
        assert result["contact"][int(t * 60)].any()
        assert _near(_frame(decoded, t), CONTACT) > 40, t
    assert not result["contact"][int(4.25 * 60)].any()
    assert _near(_frame(decoded, 4.25), CONTACT) < 5


def test_grf_arrows_are_drawn_where_there_is_force(result: dict[str, np.ndarray],
                                                   decoded: np.ndarray) -> None:
    assert _near(_frame(decoded, 1.5), ARROW, tol=50) > 100
    quiet = dict(result)
    quiet["grf"] = np.zeros_like(result["grf"])
    # no force, no arrow: the same frame rendered without GRF (uncompressed frames)
    from services.render.video import frames, plan

    p = plan(quiet, 2.0)
    frame = [f for k, f in enumerate(frames(p)) if k == 45][0].astype(np.int16)
    assert _near(frame, ARROW, tol=50) < 5


def test_the_time_overlay_changes_with_time(decoded: np.ndarray) -> None:
    box = (slice(5, 35), slice(5, 130))
    a, b = _frame(decoded, 1.0)[box], _frame(decoded, 4.0)[box]
    assert (a.min(axis=-1) > 230).mean() > 0.3 and (a.max(axis=-1) < 90).sum() > 30  # text
    assert np.abs(a - b).max() > 100  # other digits


def test_bad_results_are_named(result: dict[str, np.ndarray]) -> None:
    with pytest.raises(ValueError, match="joint_pos"):
        render_input({k: v for k, v in result.items() if k != "joint_pos"})
    bad = dict(result, grf=result["grf"][:, :1])
    with pytest.raises(ValueError, match=r"grf has shape \(360, 1, 3\); expected 360×2×3"):
        render_input(bad)
    nan = dict(result, joint_quat=result["joint_quat"].copy())
    nan["joint_quat"][7, 3, 0] = np.nan
    with pytest.raises(ValueError, match="joint_quat has non-finite values in 1 frame"):
        render_input(nan)
    with pytest.raises(ValueError, match="seconds"):
        render_video(result, Path("unused.mp4"), seconds=0.0)


def test_frames_are_subsampled_from_60_hz(result: dict[str, np.ndarray]) -> None:
    inp = render_input(result)
    assert inp.frame_indices(1.0, 30.0).tolist() == list(range(0, 60, 2))
    assert len(inp.frame_indices(None, 30.0)) == int(SECONDS * 30)


def test_render_stage_reports_progress_and_honours_cancel(result: dict[str, np.ndarray],
                                                          tmp_path: Path) -> None:
    from services.pipeline import PipelineCancelled, render_result, stage_start

    seen: list[tuple[str, float]] = []
    timing = render_result(result, tmp_path / "v.mp4", on_progress=lambda s, p: seen.append(
        (s, p)))
    assert set(timing) == {"render"} and timing["render"] > 0
    assert seen[0] == ("render", stage_start("render")) and seen[-1] == ("done", 1.0)
    assert [p for _, p in seen] == sorted(p for _, p in seen)
    calls = {"n": 0}

    def cancelled() -> bool:
        calls["n"] += 1
        return calls["n"] > 2  # after the stage has started

    with pytest.raises(PipelineCancelled):
        render_result(result, tmp_path / "c.mp4", cancelled=cancelled)
    assert not (tmp_path / "c.mp4").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]  # no partial file either


def test_a_forked_child_refuses_to_render_instead_of_hanging(video: Path) -> None:
    """This process has rendered (the fixtures): its forked child must fail fast."""
    from services.render.gl import RenderUnavailable, offscreen_renderer

    pid = os.fork()
    if pid == 0:  # the child: exit 3 on the clear error, 4 on anything else
        code = 4
        try:
            offscreen_renderer(W, H)
        except RenderUnavailable:
            code = 3
        finally:
            os._exit(code)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            assert os.waitstatus_to_exitcode(status) == 3
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    os.waitpid(pid, 0)
    pytest.fail("the forked child hung")


def test_frames_are_the_same_however_the_video_is_chunked(result: dict[str, np.ndarray],
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    from services.render import video

    p = video.plan(result, 1.0)
    whole = np.stack(list(video.frames(p))).astype(np.int16)
    monkeypatch.setattr(video, "CHUNK_FRAMES", 7)
    chunked = np.stack(list(video.frames(p))).astype(np.int16)
    assert whole.shape == (30, H, W, 3)
    # llvmpipe may resolve a multisampled edge pixel or two a level apart from run to run
    diff = np.abs(whole - chunked).max(axis=-1)
    assert diff.max() <= 8 and (diff > 0).sum(axis=(1, 2)).max() <= 4, (diff > 0).sum()
    assert not np.array_equal(whole[0], whole[-1])  # the subject moved


def test_the_one_mesh_scene_draws_what_the_parts_scene_draws(result: dict[str, np.ndarray]
                                                             ) -> None:
    """The humanoid merged into one mesh and posed on the CPU puts every part where the
    one-node-per-part scene (the renderer before it) puts it, in the same colours, contact
    highlight and arrows included, in 3 draw calls instead of ~30."""
    from services.render import mesh
    from services.render.gl import pyrender_module
    from services.render.scene import PartsScene
    from services.render.video import frames, plan

    p = plan(result, SECONDS)
    pick = slice(0, None, 9)  # 20 frames across the walk: contact, no contact, no force
    one = np.stack(list(frames(p, overlay=False))[pick]).astype(np.int16)
    parts = np.stack(list(frames(p, overlay=False, scene_type=PartsScene))[pick]
                     ).astype(np.int16)
    diff = np.abs(one - parts).max(axis=-1)
    assert (diff > 8).mean() < 1e-4, (diff > 8).mean()  # edge pixels at most
    assert all(_body_mask(f).sum() > 1500 for f in one)
    assert _near(one[3], ARROW, tol=20) > 100 and _near(one[3], CONTACT, tol=20) > 40
    pr = pyrender_module()
    scenes = (mesh.MeshScene(pr, p.figure, W / H, p.camera.yfov),
              PartsScene(pr, p.figure, W / H, p.camera.yfov))
    draws = [sum(len(m.primitives) for m in s.scene.meshes) for s in scenes]
    assert draws[0] == 3 and draws[1] >= 30, draws


def test_the_bench_measures_both_scenes_in_alternating_rounds(result: dict[str, np.ndarray]
                                                              ) -> None:
    from services.render.bench import limits, paired_fps
    from services.render.video import plan

    p = plan(result, 1.0)
    r = paired_fps(p, W, H, rounds=2)
    assert set(r["fps"]) == set(r["cpu_ms_per_frame"]) == {"one_mesh", "parts"}
    assert all(len(v) == 2 and min(v) > 0 for v in r["fps_per_round"].values())
    ratios = [b / a for a, b in zip(r["fps_per_round"]["parts"],
                                    r["fps_per_round"]["one_mesh"], strict=True)]
    assert r["speedup_range"][0] <= r["speedup_median"] <= r["speedup_range"][1]
    assert r["speedup_median"] == pytest.approx(float(np.median(ratios)), rel=0.05)
    assert min(r["cpu_ms_per_frame"].values()) > 0
    fake = {"encode_fps": 100.0, "per_frame_ms": {
        name: {"pose_ms": 1.0, "render_ms": 9.0, "overlay_ms": 1.0,
               "empty_scene_render_ms": 4.0, "draw_calls": n, "samples": s}
        for name, n, s in (("one_mesh", 3, 0), ("parts", 32, 4))}}
    words = limits(fake)
    assert "3 draw calls" in words and "32 draw calls" in words
    assert "no multisampling" in words and "4× multisample resolve" in words


def test_without_multisampling_only_edges_change(result: dict[str, np.ndarray]) -> None:
    """The preview draws without multisampling (a frame's CPU time more than halved on
    llvmpipe): the same picture as pyrender's 4× but for edge pixels, the grid fading out
    with distance instead of blurring into the floor."""
    from services.render.gl import offscreen_renderer
    from services.render.video import SAMPLES, frames, plan

    p = plan(result, 1.0)
    plain = np.stack(list(frames(p, overlay=False))).astype(np.int16)
    four = np.stack(list(frames(p, overlay=False, renderer=offscreen_renderer(W, H, slot=2))))
    diff = np.abs(plain - four.astype(np.int16)).max(axis=-1)
    assert SAMPLES == 0
    assert (diff > 8).mean() < 0.03 and (diff > 40).mean() < 0.005, (diff > 8).mean()
    assert all(_body_mask(f).sum() > 1500 for f in plain)
    with pytest.raises(ValueError, match="samples=3"):
        offscreen_renderer(W, H, samples=3)


def test_the_grid_fades_into_the_floor_with_distance() -> None:
    from services.render.scene import FLOOR, GRID, GRID_FADE_M, grid_lines

    pos, rgba = grid_lines()
    assert pos.shape == (len(rgba), 3) and len(pos) % 2 == 0
    dist = np.linalg.norm(pos[:, :2], axis=1)
    near, far = dist <= GRID_FADE_M[0], dist >= GRID_FADE_M[1]
    assert near.any() and far.any()
    assert dist.reshape(-1, 2).min(axis=1).max() < GRID_FADE_M[1]  # none drawn as floor only
    a = rgba[:, 3:]
    assert 0 < a.min() == a.max() < 1  # translucent: drawn after the opaque meshes
    shown = a * rgba[:, :3] + (1 - a) * np.asarray(FLOOR)  # blended over the floor
    assert np.allclose(shown[near], GRID, atol=1e-6)
    assert np.allclose(shown[far], FLOOR, atol=1e-6)
