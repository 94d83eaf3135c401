"""The exported HTML animation, opened for real: headless Chromium loads the file offline
(networking disabled) and its screenshot must show the runner (pixel statistics).

The screenshot is kept as a test artefact under ``tests/artifacts/`` (gitignored).

Run as a script to regenerate the README picture of the default pose::

    python tests/validation/test_browser_animation.py --readme-image   # -> docs/images/runner.png
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread, imsave

pytestmark = pytest.mark.browser

TESTS_DIR = Path(__file__).resolve().parent
ARTIFACTS = TESTS_DIR / "artifacts"
README_IMAGE = TESTS_DIR.parents[1] / "docs" / "images" / "runner.png"
WINDOW = (1280, 720)

#: Flag sets tried in turn until WebGL renders (SwiftShader fallbacks for GPU-less hosts).
GL_VARIANTS: tuple[tuple[str, ...], ...] = (
    (),
    ("--use-angle=swiftshader", "--enable-unsafe-swiftshader"),
    ("--use-gl=swiftshader",),
)


def find_chromium() -> str | None:
    """Path of the Chromium executable, or None."""
    for name in ("chromium", "chromium-browser"):
        exe = shutil.which(name)
        if exe:
            return exe
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


def screenshot(
    html: Path,
    png: Path,
    extra: tuple[str, ...] = (),
    budget_ms: int | None = None,
    timeout_s: float = 45.0,
) -> subprocess.CompletedProcess:
    """Load ``html`` in headless Chromium (no network) and write a screenshot ``png``.

    ``budget_ms``: Chromium's ``--virtual-time-budget`` (None: screenshot after load). The
    page's render loop never idles, and with a budget Chromium sometimes never writes the
    screenshot (measured: 1 of 6 starts with 6000 ms, 3 of 6 with 1500 ms hung for the
    whole 25 s allowed, 0 of 6 without a budget; one CI run failed on it). A run that does
    not finish within ``timeout_s`` seconds is killed with its child processes and
    returned with return code -9 (and no screenshot), so callers can try again."""
    exe = find_chromium()
    assert exe is not None
    # ignore_cleanup_errors: a killed browser's children may still be writing the profile.
    with tempfile.TemporaryDirectory(
        prefix="chromium-profile-", ignore_cleanup_errors=True
    ) as profile:
        cmd = [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            f"--user-data-dir={profile}",
            f"--window-size={WINDOW[0]},{WINDOW[1]}",
            *([] if budget_ms is None else [f"--virtual-time-budget={budget_ms}"]),
            *extra,
            f"--screenshot={png}",
            html.resolve().as_uri(),
        ]
        # Own session, so that a hung browser is killed with its process group (helpers
        # that start sessions of their own, e.g. crashpad, end with the browser).
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        try:
            out, err = proc.communicate(timeout=timeout_s)
            code = proc.returncode
        except subprocess.TimeoutExpired:
            # Seen in CI and here: some starts never write the screenshot. Report it like
            # a failed run, so that ``render`` tries again.
            _kill_group(proc.pid)
            try:
                out, err = proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                out, err = "", ""
            err, code = f"{err}\n[timed out after {timeout_s} s]", -9
        finally:
            _kill_group(proc.pid)  # children left behind by a finished browser too
        return subprocess.CompletedProcess(cmd, code, out, err)


def _kill_group(pgid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def body_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the bodies' skin colour (diffuse 0.8, 0.65, 0.55, shaded): warm, R > G > B."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    rs = np.maximum(r, 1e-6)
    return (
        (r > 0.3)
        & (r > g)
        & (g > b)
        & (r - b > 0.12)
        & (g / rs > 0.6)
        & (g / rs < 0.95)
        & (b / rs > 0.4)
    )


def red_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the right foot's GRF arrow (saturated red)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 0.4) & (g < 0.35 * r) & (b < 0.35 * r)


def pixel_stats(png: Path) -> dict[str, float]:
    """Fractions of non-background, body-coloured and arrow-red pixels; body height."""
    rgb = imread(png)[..., :3].astype(float)
    corner = rgb[0, 0]
    body = body_mask(rgb)
    rows = np.flatnonzero(body.any(axis=1))
    return {
        "height_px": float(rgb.shape[0]),
        "width_px": float(rgb.shape[1]),
        "non_background": float((np.abs(rgb - corner).max(axis=-1) > 0.08).mean()),
        "body": float(body.mean()),
        "red": float(red_mask(rgb).mean()),
        "body_extent": float((rows[-1] - rows[0] + 1) / rgb.shape[0]) if rows.size else 0.0,
        "std": float(rgb.std()),
    }


def render(html: Path, png: Path) -> tuple[dict[str, float], tuple[str, ...], str]:
    """Screenshot with the first GL variant that draws the bodies; last, the default flags
    once more with a 2 s virtual-time budget (for a host that takes the screenshot before
    the first frame is drawn)."""
    log = ""
    for extra, budget in [*((e, None) for e in GL_VARIANTS), ((), 2000)]:
        png.unlink(missing_ok=True)
        proc = screenshot(html, png, extra, budget_ms=budget)
        label = f"flags {extra}, " + ("no budget" if budget is None else f"budget {budget} ms")
        log += f"$ {label}: rc={proc.returncode}\n{proc.stderr[-2000:]}\n"
        if png.exists() and pixel_stats(png)["body"] > 0.002:
            return pixel_stats(png), extra, log
    return (pixel_stats(png) if png.exists() else {}), (), log


def synthetic_run(model, n: int = 16, duration: float = 0.5):
    """Short synthetic motion: knee flexion oscillation, pelvis_tx advancing at 3 m/s,
    and a constant 2 BW vertical force under the right foot."""
    t = np.linspace(0.0, duration, n)
    w = 2.0 * np.pi * t / duration
    q = np.tile(model.dofs.default, (n, 1))
    q[:, model.dofs.index("knee_angle_r")] = -0.4 * (1.0 - np.cos(w))
    q[:, model.dofs.index("knee_angle_l")] = -0.4 * (1.0 + np.cos(w))
    q[:, model.dofs.index("pelvis_tx")] = 3.0 * t
    grf = np.zeros((n, 6))
    grf[:, 1] = 2.0
    return t, q, grf


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = find_chromium()
    if exe is None:
        pytest.skip("headless browser test needs Chromium: apt-get install -y chromium")
    return exe


def test_exported_html_shows_the_runner(chromium: str) -> None:
    from runmad_drake.model import load_runmad
    from runmad_drake.viz.meshcat_playback import export_html

    model = load_runmad()
    ARTIFACTS.mkdir(exist_ok=True)
    html = ARTIFACTS / "animation.html"
    png = ARTIFACTS / "animation_screenshot.png"
    t, q, grf = synthetic_run(model)
    export_html(model, t, q, html, grf=grf, fps=30.0, loop=False)
    stats, flags, log = render(html, png)
    assert png.exists(), f"chromium wrote no screenshot:\n{log}"
    assert stats["height_px"] == WINDOW[1] and stats["width_px"] == WINDOW[0]
    assert stats["non_background"] > 0.05, f"blank page? {stats}\n{log}"
    assert stats["body"] > 0.002, f"no body-coloured pixels (WebGL not rendering?) {stats}\n{log}"
    assert stats["body_extent"] > 0.25, f"the runner should span a good part of the height {stats}"
    assert stats["red"] > 2e-5, f"right-foot GRF arrow not visible {stats}"


def write_readme_image(
    path: Path = README_IMAGE, pad: int = 40, q: np.ndarray | None = None
) -> Path:
    """Side view of a pose (default: the model's default pose), cropped around the
    runner, as a small PNG."""
    from runmad_drake.model import load_runmad
    from runmad_drake.viz.meshcat_playback import export_html

    model = load_runmad()
    pose = model.dofs.default if q is None else np.asarray(q, dtype=float)
    with tempfile.TemporaryDirectory() as tmp:
        html, png = Path(tmp) / "pose.html", Path(tmp) / "pose.png"
        export_html(model, [0.0], pose[None, :], html, contact_points=True)
        stats, _, log = render(html, png)
        if stats.get("body", 0.0) <= 0.002:
            raise RuntimeError(f"the runner was not rendered:\n{log}")
        rgb = imread(png)[..., :3]
    body = body_mask(rgb)
    rows, cols = np.flatnonzero(body.any(axis=1)), np.flatnonzero(body.any(axis=0))
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad, rgb.shape[0])
    half = max((r1 - r0) * 2 // 3, (cols[-1] - cols[0]) // 2 + pad)
    cc = (cols[0] + cols[-1]) // 2
    c0, c1 = max(cc - half, 0), min(cc + half, rgb.shape[1])
    path.parent.mkdir(parents=True, exist_ok=True)
    imsave(path, np.ascontiguousarray(rgb[r0:r1, c0:c1]))
    return path


if __name__ == "__main__":
    if "--readme-image" in sys.argv[1:]:
        out = write_readme_image()
        print(f"wrote {out} ({out.stat().st_size} bytes)")
    else:
        sys.exit(pytest.main([__file__, "-v"]))
