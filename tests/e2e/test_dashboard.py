"""End-to-end: the dashboard in Debian's Chromium (Playwright, never a downloaded browser)
against the real embedded stack (`grip serve --with-worker`): sign in, upload a synthetic
session by the form, watch its live progress reach done, the preview video plays, the 3D view
and the plots draw, the report fits one printed page, and a bad upload shows the server's
problem at its field. Screenshots go to var/e2e/."""

from __future__ import annotations

import base64
import contextlib
import io
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
ARTIFACTS = ROOT / "var" / "e2e"
CLI = [sys.executable, "-m", "services.cli.platform"]
EMAIL, PASSWORD = "clinician@e2e.test", "e2e-passphrase-1"
PROCESS_TIMEOUT_MS = 150_000
RENDER_TIMEOUT_MS = 180_000
LEFT_RGB, RIGHT_RGB = (31, 111, 209), (224, 115, 27)  # the dashboard's side colours

pytestmark = pytest.mark.timeout(420)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _shot(page, name: str, **kw) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), **kw)
    return path


def _colour_share(png: bytes, rgb: tuple[int, int, int], tol: int = 40) -> float:
    """Share of the image's pixels within `tol` of colour `rgb`."""
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    return float((np.abs(a - np.array(rgb)).max(axis=-1) <= tol).mean())


def _distinct_colours(png: bytes) -> int:
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    return len(np.unique(a.reshape(-1, 3) // 8, axis=0))


# ---------------------------------------------------------------- the stack and the browser

@pytest.fixture(scope="module")
def built_web() -> Path:
    """web/dist, built (npm ci and npm run build) when missing or older than its sources."""
    if shutil.which("npm") is None:
        pytest.fail("npm is not installed: the dashboard needs Node.js 20.19+ and npm")
    done = subprocess.run(["make", "-s", "web"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, f"make web failed:\n{done.stdout}\n{done.stderr}"
    index = ROOT / "web" / "dist" / "index.html"
    assert index.is_file(), "make web did not produce web/dist/index.html"
    return index.parent


@pytest.fixture(scope="module")
def stack(built_web: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`grip serve --with-worker` on a free port with its own var dir and a clinician."""
    base = tmp_path_factory.mktemp("e2e-stack")
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRIP_")}
    if "GRIP_WEIGHTS_DIR" in os.environ:
        env["GRIP_WEIGHTS_DIR"] = os.environ["GRIP_WEIGHTS_DIR"]
    env.update({"GRIP_VAR_DIR": str(base / "var"), "GRIP_PORT": str(port),
                "GRIP_SSE_POLL_S": "0.1", "PYTHONUNBUFFERED": "1", "C_FORCE_ROOT": "1"})
    for args in (["admin", "create-key", "--email", EMAIL, "--org", "e2e-clinic",
                  "--role", "clinician"], ["admin", "set-password", "--email", EMAIL]):
        done = subprocess.run([*CLI, *args], cwd=ROOT, capture_output=True, text=True,
                              env={**env, "GRIP_NEW_PASSWORD": PASSWORD}, timeout=120)
        assert done.returncode == 0, f"grip {' '.join(args)}:\n{done.stdout}\n{done.stderr}"
    log = base / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([*CLI, "serve", "--with-worker", "--port", str(port)], cwd=base,
                                env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                    break
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"grip serve did not become ready:\n{log.read_text()[-4000:]}")
            time.sleep(0.3)
        yield url
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shutil.copy(log, ARTIFACTS / "serve.log")


@pytest.fixture(scope="module")
def session_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 10 s synthetic walk (`grip synth`) and a copy of it with NaN accelerations."""
    out = tmp_path_factory.mktemp("e2e-synth")
    done = subprocess.run([sys.executable, "-m", "services.cli", "synth", "--out", str(out),
                           "--sequences", "1", "--seconds", "10", "--seed", "5"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    good = out / "seq_00000.npz"
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["imu_acc"] = arrays["imu_acc"].copy()
    arrays["imu_acc"][100:130, 2] = np.nan
    bad = out / "broken_walk.npz"
    np.savez(bad, **arrays)
    return good, bad


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (scripts/install.sh "
                    "does so as root: apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def page(browser, stack: str) -> Iterator[object]:
    """A signed-in tab at 1280×800 (signing in is the first check)."""
    context = browser.new_context(viewport={"width": 1280, "height": 800}, base_url=stack,
                                  accept_downloads=True)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto("/runs/1")  # a client route: the API falls back to the app, which asks to sign in
    page.wait_for_url("**/signin")
    page.get_by_label("Email").fill(EMAIL)
    page.get_by_label("Password").fill("wrong-password")
    page.get_by_role("button", name="Sign in", exact=True).click()
    page.get_by_role("alert").filter(has_text="wrong email or password").wait_for()
    page.get_by_label("Password").fill(PASSWORD)
    _shot(page, "01-signin")
    page.get_by_role("button", name="Sign in", exact=True).click()
    page.wait_for_url("**/runs/1")
    page.goto("/sessions")
    page.get_by_role("heading", name="Sessions").wait_for()
    yield page
    context.close()
    assert not errors, f"uncaught errors in the page: {errors}"


@pytest.fixture(scope="module")
def run_page(page, session_files: tuple[Path, Path]) -> dict[str, object]:
    """Upload the walk through the form (new subject), then follow the run to done."""
    good, _ = session_files
    events: list[str] = []
    page.on("request", lambda r: events.append(r.url) if r.url.endswith("/events") else None)
    page.get_by_role("link", name="Upload", exact=True).click()
    page.get_by_label(re.compile("^Session file")).set_input_files(str(good))
    page.get_by_label("Subject", exact=True).select_option("new")
    page.get_by_label("Subject code").fill("E2E-001")
    page.get_by_label("Height (m)").fill("1.62")
    page.get_by_label("Mass (kg)").fill("55")
    page.get_by_label("Recorded at").fill("2026-03-01T09:30")
    page.get_by_label("Notes").fill("end-to-end walk")
    _shot(page, "02-upload-form")
    page.get_by_role("button", name="Upload and process").click()
    page.wait_for_url(re.compile(r"/runs/\d+$"))
    run_id = int(page.url.rsplit("/", 1)[1])
    seen = set()
    chip = page.locator("h1 .chip")
    deadline = time.monotonic() + PROCESS_TIMEOUT_MS / 1000
    while time.monotonic() < deadline:
        status = chip.get_attribute("data-status") or ""
        seen.add(status)
        if status in ("succeeded", "failed", "cancelled"):
            break
        if status == "running" and "progress-shot" not in seen:
            seen.add("progress-shot")
            _shot(page, "03-run-progress")
        page.wait_for_timeout(100)
    return {"id": run_id, "statuses": seen, "event_requests": list(events),
            "url": page.url, "status": chip.get_attribute("data-status")}


# ---------------------------------------------------------------- the checks

def test_sign_in_reaches_the_sessions(page) -> None:
    assert page.get_by_text(EMAIL).is_visible()
    _shot(page, "01b-sessions-empty")


def test_upload_progress_reaches_done_live(page, run_page) -> None:
    assert run_page["status"] == "succeeded", run_page
    assert run_page["event_requests"], "the run page did not follow the run's event stream"
    assert page.url == run_page["url"]  # no reload: the chip changed through the stream
    page.get_by_role("heading", name="Gait metrics").wait_for()
    table = page.get_by_test_id("metrics-table")
    table.wait_for()
    speed = table.get_by_role("row").filter(has_text="Walking speed").inner_text()
    # the table shows the API's figures: the walking speed to 2 decimals, or "–" where the
    # analysis found no complete stride
    base = run_page["url"].rsplit("/runs/", 1)[0]
    gait = page.request.get(f"{base}/api/v1/runs/{run_page['id']}/metrics").json()
    want = gait["metrics"]["gait"].get("speed_mps")
    if want is None:
        assert "–" in speed, speed
    else:
        assert f"{want:.2f}" in speed, (speed, want)
    _shot(page, "04-run-1280", full_page=True)
    page.get_by_role("link", name="Sessions", exact=True).click()
    row = page.locator("tr", has_text="E2E-001")
    row.locator(".chip[data-status=succeeded]").wait_for()
    _shot(page, "05-sessions")
    page.go_back()
    page.wait_for_url(re.compile(r"/runs/\d+$"))


def test_the_3d_view_draws_and_plays(page, run_page) -> None:
    canvas = page.get_by_test_id("viewer-canvas")
    canvas.wait_for()
    page.wait_for_timeout(300)
    still = canvas.screenshot()
    assert _distinct_colours(still) > 30, "the 3D canvas is blank"
    assert _colour_share(still, LEFT_RGB) > 0.001 and _colour_share(still, RIGHT_RGB) > 0.001
    (ARTIFACTS / "06-viewer.png").write_bytes(still)
    # keyboard: the motion region plays and pauses with Space, the slider ends with End
    region = page.get_by_role("region", name="Reconstructed motion")
    region.focus()
    page.keyboard.press("Space")
    page.get_by_role("button", name="Pause").wait_for()
    page.wait_for_timeout(800)
    page.keyboard.press("Space")
    page.get_by_role("button", name="Play").wait_for()
    moved = canvas.screenshot()
    assert moved != still, "playing did not move the skeleton"
    slider = page.get_by_role("slider", name="Time")
    assert float(slider.input_value()) > 0.3
    slider.focus()
    page.keyboard.press("End")
    assert page.locator(".clock").inner_text().startswith("0:10.0")
    page.get_by_label("Playback speed").select_option("2")


def test_plots_are_drawn_on_one_time_cursor(page, run_page) -> None:
    hip = page.get_by_test_id("plot-hip")
    hip.scroll_into_view_if_needed()
    png = hip.locator("canvas").screenshot()
    (ARTIFACTS / "07-plot-hip.png").write_bytes(png)
    assert _colour_share(png, LEFT_RGB, 30) > 0.002, "no left hip curve"
    assert _colour_share(png, RIGHT_RGB, 30) > 0.002, "no right hip curve"
    for plot in ("plot-knee", "plot-ankle", "plot-grf", "plot-moments"):
        assert page.get_by_test_id(plot).locator("canvas").count() == 1
    # seeking moves every plot's cursor to the same place
    page.get_by_role("slider", name="Time").fill("2.5")
    xs = {page.get_by_test_id(p).locator(".time-cursor").evaluate("e => e.style.transform")
          for p in ("plot-hip", "plot-knee", "plot-grf")}
    assert len(xs) == 1 and xs != {""}, xs
    # a click on a plot moves the shared cursor (the slider follows)
    box = page.get_by_test_id("plot-knee").locator(".u-over").bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.75, box["y"] + box["height"] / 2)
    assert float(page.get_by_role("slider", name="Time").input_value()) > 6.0


def test_downloads_use_the_browser_session(page, run_page) -> None:
    with page.expect_download() as got:
        page.get_by_role("link", name="Results (result.npz)").click()
    path = got.value.path()
    with np.load(path) as z:
        assert "joint_pos" in z.files
    with page.expect_download() as got:
        page.get_by_role("link", name=re.compile("^CSV")).click()
    assert got.value.suggested_filename.endswith(".csv")


def test_tablet_width_fits(page, run_page) -> None:
    page.set_viewport_size({"width": 768, "height": 1024})
    try:
        page.wait_for_timeout(400)
        overflow = page.evaluate("() => document.documentElement.scrollWidth")
        assert overflow <= 768, f"the run page is {overflow} px wide at 768 px"
        _shot(page, "08-run-768", full_page=True)
    finally:
        page.set_viewport_size({"width": 1280, "height": 800})


def test_report_prints_on_one_page(page, run_page) -> None:
    page.goto(f"/runs/{run_page['id']}/report")
    report = page.get_by_test_id("report")
    report.wait_for()
    assert "E2E-001" in report.inner_text()
    assert report.locator("canvas").count() >= 8
    assert report.get_by_role("row").filter(has_text="Cadence").count() == 1
    _shot(page, "09-report", full_page=True)
    pdf = page.pdf(format="A4", print_background=True, prefer_css_page_size=True)
    (ARTIFACTS / "09-report.pdf").write_bytes(pdf)
    pages = len(re.findall(rb"/Type\s*/Page(?!s)", pdf))
    assert pages == 1, f"the printed report has {pages} pages"
    page.go_back()


def test_a_bad_upload_shows_the_problem_at_its_field(page, session_files) -> None:
    _, bad = session_files
    page.goto("/upload")
    page.get_by_role("heading", name="Upload a session").wait_for()
    data = base64.b64encode(bad.read_bytes()).decode()
    page.evaluate(
        """([b64, name]) => {
            const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
            const dt = new DataTransfer();
            dt.items.add(new File([bytes], name));
            const zone = document.querySelector('[data-testid=dropzone]');
            for (const type of ['dragenter', 'dragover', 'drop'])
              zone.dispatchEvent(new DragEvent(type, {bubbles: true, cancelable: true,
                                                      dataTransfer: dt}));
        }""",
        [data, bad.name],
    )
    page.get_by_text(bad.name).wait_for()
    page.get_by_role("button", name="Upload and process").click()
    error = page.locator('[data-field="file"] [data-error-for="file"]')
    error.wait_for()
    assert "imu_acc" in error.inner_text() and "non-finite" in error.inner_text()
    assert page.locator("#session-file").get_attribute("aria-invalid") == "true"
    _shot(page, "10-bad-upload-file", full_page=True)
    # a new subject's implausible height comes back from the server at the height field
    page.get_by_label("Subject", exact=True).select_option("new")
    page.get_by_label("Subject code").fill("E2E-TALL")
    page.get_by_label("Height (m)").fill("3.4")
    page.get_by_role("button", name="Upload and process").click()
    height = page.locator('[data-field="height"] [data-error-for="height"]')
    height.wait_for()
    assert "2.5" in height.inner_text()
    _shot(page, "10-bad-upload-height", full_page=True)


def test_the_preview_video_plays(page, run_page) -> None:
    page.goto(f"/runs/{run_page['id']}")
    video = page.get_by_test_id("preview-video")
    try:
        video.wait_for(timeout=RENDER_TIMEOUT_MS)
    except Exception:
        _shot(page, "11-video-missing")
        raise AssertionError("no preview.mp4 artifact appeared (the render stage) within "
                             f"{RENDER_TIMEOUT_MS / 1000:.0f} s") from None
    video.scroll_into_view_if_needed()
    video.evaluate("v => v.play()")
    page.wait_for_function(
        "() => { const v = document.querySelector('[data-testid=preview-video]');"
        " return v.readyState >= 3 && v.currentTime > 0.2; }", timeout=30_000)
    state = video.evaluate("v => [v.readyState, v.videoWidth, v.videoHeight, v.error]")
    assert state[0] >= 3 and state[1] == 640 and state[2] == 360 and state[3] is None, state
    _shot(page, "11-video")


def test_a_raw_device_recording_shows_its_calibration_quality(page, tmp_path) -> None:
    """A raw recording's .zip through the form: the run page shows the calibration residuals
    per device, and the insole whose gain is off is flagged at its row and at the top."""
    import zipfile

    from services.motion.activities import Stand, Walk
    from services.motion.gait_params import GaitParams, Subject
    from services.motion.procedural import generate
    from services.sensors.devices import write_generic
    from services.sensors.devices.simulate import simulate

    m = generate([Stand(3.0), Walk(10, GaitParams(speed=1.2)), Stand(1.0)],
                 Subject(1.7, 68.0), 240.0)
    sim = simulate(m, np.random.default_rng(3))
    sim.raw.insoles["right"].pressure *= 3.0  # one insole reads three times too high
    folder = write_generic(sim.raw, tmp_path / "raw-walk", sim.rates)
    archive = tmp_path / "raw-walk.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        for f in folder.iterdir():
            z.write(f, f.name)
    page.goto("/upload")
    page.get_by_label(re.compile("^Session file")).set_input_files(str(archive))
    page.get_by_role("button", name="Upload and process").click()
    page.wait_for_url(re.compile(r"/runs/\d+$"))
    card = page.get_by_test_id("calibration-quality")
    card.wait_for()
    assert card.get_by_role("row").count() == 7  # the header and six devices
    wrist = card.locator("tr[data-device=left_wrist]")
    assert wrist.locator(".chip").inner_text() == "ok"
    right = card.locator("tr[data-device=right]")
    assert "body weights in single support" in right.inner_text()
    assert "flags 2 devices" in page.get_by_test_id("calibration-notice").inner_text()
    card.scroll_into_view_if_needed()
    _shot(page, "12-calibration-quality", full_page=True)
