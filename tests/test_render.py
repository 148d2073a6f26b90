"""mrdlib.render: GL frames of a real dancer with the body visible and moving, the follow camera,
left/right colours, panels and views, the matplotlib fallback (in a subprocess: PyOpenGL picks its
platform once per process), MP4 with sound of the right duration, GIF, contact sheet."""
from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import numpy as np
import pytest

from mrdlib import render
from mrdlib.errors import DataError, MrdError
from mrdlib.render.scene import RenderConfig
from mrdlib.skeleton import SMPL24

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
W, H = 160, 120


def body_masks(img: np.ndarray) -> tuple:
    """(blue, orange) boolean masks of the left-side and right-side body colours."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    blue = (b > r + 40) & (b > g + 10)
    orange = (r > b + 60) & (r > g + 20)
    return blue, orange


def rest_joints(n: int = 1, height: float = 0.95) -> np.ndarray:
    return np.repeat((SMPL24.rest_joints() + [0, height, 0])[None], n, axis=0)


@pytest.fixture(scope="module")
def real_motion(real_paths):
    """A real AIST++ dance (conftest's ``real_paths``: data_stubs/aistpp_real)."""
    from mrdlib.data import aistpp
    return aistpp.load_motion(real_paths[0])


def test_backend_is_gl_where_egl_works():
    name = render.backend()
    assert name in render.BACKENDS
    if render.egl_display_works() and not os.environ.get("MRD_RENDER_BACKEND"):
        assert name in ("egl", "osmesa"), "EGL initialises but rendering fell back to matplotlib"


def test_msaa_setting_changes_the_gl_image():
    if render.backend() == "matplotlib":
        pytest.skip("no GL here")
    j = rest_joints()
    sharp = render.render_frames(j, W, H, config=RenderConfig(msaa=0))
    smooth = render.render_frames(j, W, H, config=RenderConfig(msaa=4))
    again = render.render_frames(j, W, H, config=RenderConfig(msaa=0))
    assert (sharp != smooth).any()
    np.testing.assert_array_equal(sharp, again)                  # deterministic, and switchable


def _pyopengl_version() -> tuple:
    from importlib.metadata import version
    return tuple(int(x) for x in version("PyOpenGL").split(".")[:3])


@pytest.mark.skipif(not ctypes.util.find_library("OSMesa"), reason="libOSMesa not installed")
def test_osmesa_backend_in_a_subprocess():
    if _pyopengl_version() < (3, 1, 7):
        pytest.skip("OSMesa needs PyOpenGL >= 3.1.7")
    code = ("import numpy as np\nfrom mrdlib import render\nfrom mrdlib.skeleton import SMPL24\n"
            "f = render.render_frames(SMPL24.rest_joints() + [0, 0.95, 0], 160, 120)\n"
            "r, b = f[..., 0].astype(int), f[..., 2].astype(int)\n"
            "print(render.backend(), (b > r + 40).mean() > 0.004)\n")
    env = dict(os.environ, MRD_RENDER_BACKEND="osmesa")
    env.pop("PYOPENGL_PLATFORM", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "osmesa True"


def test_real_dancer_renders_visible_and_moving(real_motion):
    clip = real_motion.crop(0, 61)
    frames = render.render_frames(clip, W, H, progress=False)
    assert frames.shape == (61, H, W, 3) and frames.dtype == np.uint8
    for t in (0, 30, 60):
        blue, orange = body_masks(frames[t])
        assert blue.mean() > 0.004 and orange.mean() > 0.004, f"frame {t}: body hardly visible"
        assert (blue | orange).mean() > 0.015
    assert np.abs(frames[0].astype(int) - frames[60]).mean() > 1.0      # the dancer moves
    assert np.abs(frames[0].astype(int) - frames[1]).max() > 0


def test_left_is_blue_on_the_right_of_a_front_view_and_left_of_a_back_view():
    j = rest_joints()
    cols = np.arange(W)
    for view, left_on_right in (("front", True), ("back", False)):
        img = render.render_frames(j, W, H, view=view)[0]
        blue, orange = body_masks(img)
        bx = (blue * cols).sum() / blue.sum()
        ox = (orange * cols).sum() / orange.sum()
        assert (bx > ox) == left_on_right, view


def test_camera_follows_a_travelling_dancer():
    n = 90
    j = rest_joints(n)
    j[..., 0] += np.linspace(0, 4.0, n)[:, None]         # walks 4 m to its left over 3 s
    frames = render.render_frames(j, W, H, fps=30)
    for t in (0, n - 1):
        blue, orange = body_masks(frames[t])
        body = blue | orange
        cx = (body * np.arange(W)).sum() / body.sum()
        assert W / 4 < cx < 3 * W / 4, f"frame {t}: dancer left the picture (x = {cx:.0f})"


def test_views_side_by_side_and_panels_with_titles(real_motion):
    clip = real_motion.crop(0, 4)
    v = render.render_frames(clip, W, H, view=["front", "side", (45.0, 30.0)])
    assert v.shape == (4, H, 3 * W, 3)
    p = render.render_panels([clip, clip.crop(0, 2)], titles=["ground truth", "stage 2"], width=W,
                             height=H)
    assert p.shape == (4, H, 2 * W, 3)
    np.testing.assert_array_equal(p[3, :, W:], p[1, :, W:])    # the short one holds its last frame
    plain = render.render_panels([clip], width=W, height=H)
    assert (p[0, : H // 8, :W] != plain[0, : H // 8]).any()    # a title was written on top
    with pytest.raises(DataError, match="titles"):
        render.render_panels([clip, clip], titles=["one"])
    with pytest.raises(DataError, match="view"):
        render.render_frames(clip, W, H, view="above")


def test_one_renderer_is_reused_and_the_scene_not_rebuilt(real_motion):
    cfg = RenderConfig(width=W, height=H)
    r1 = render.frames._renderer(cfg)
    render.render_frames(real_motion.crop(0, 3), W, H)
    assert render.frames._renderer(cfg) is r1
    if hasattr(r1, "scene"):
        n_nodes = len(r1.scene.nodes)
        render.render_frames(real_motion.crop(3, 6), W, H)
        assert len(r1.scene.nodes) == n_nodes


def test_size_comes_from_the_config_unless_given():
    j = rest_joints()
    assert render.render_frames(j, config=RenderConfig(width=96, height=64)).shape == (1, 64, 96, 3)
    assert (render.render_frames(j, 48, 32, config=RenderConfig(width=96, height=64)).shape
            == (1, 32, 48, 3))
    assert render.render_frames(j).shape == (1, 240, 320, 3)


def test_bad_joints_are_refused():
    with pytest.raises(DataError, match=r"\(N, 24, 3\)"):
        render.render_frames(np.zeros((5, 22, 3)))
    bad = rest_joints(2)
    bad[1, 3, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        render.render_frames(bad)


def test_unknown_forced_backend_is_refused(monkeypatch):
    monkeypatch.setenv("MRD_RENDER_BACKEND", "vulkan")
    with pytest.raises(MrdError, match="MRD_RENDER_BACKEND"):
        render.frames._choose_backend()


def test_matplotlib_fallback_when_gl_is_forced_off():
    code = (
        "import numpy as np, sys\n"
        "from mrdlib import render\n"
        "from mrdlib.skeleton import SMPL24\n"
        "j = np.repeat((SMPL24.rest_joints() + [0, 0.95, 0])[None], 3, 0)\n"
        "j[2, :, 0] += 0.3\n"
        "f = render.render_frames(j, 160, 120)\n"
        "r, g, b = (f[..., k].astype(int) for k in range(3))\n"
        "blue = (b > r + 40) & (b > g + 10); orange = (r > b + 60) & (r > g + 20)\n"
        "cols = np.arange(160)\n"
        "bx = (blue[0] * cols).sum() / blue[0].sum();"
        " ox = (orange[0] * cols).sum() / orange[0].sum()\n"
        "print(render.backend(), f.shape, round(blue.mean(), 4) > 0.002,"
        " round(orange.mean(), 4) > 0.002, bx > ox, 'OpenGL' in sys.modules)\n"
    )
    env = dict(os.environ, MRD_RENDER_BACKEND="matplotlib")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[0] == "matplotlib (3, 120, 160, 3) True True True False"


def _decoded_audio_seconds(path: str) -> float:
    raw = subprocess.run([render.ffmpeg_exe(), "-v", "error", "-i", path, "-map", "0:a:0", "-f",
                          "s16le", "-ac", "1", "-ar", "8000", "-"], capture_output=True).stdout
    return len(raw) / 2 / 8000


def test_mp4_has_video_and_audio_of_the_video_duration(real_motion, tmp_path):
    import imageio_ffmpeg
    fps = 30
    frames = render.render_frames(real_motion.resample(fps).crop(0, 45), W, H)     # 1.5 s
    sr = 22050
    music = 0.3 * np.sin(2 * np.pi * 220 * np.arange(4 * sr) / sr)                    # 4 s: trimmed
    path = render.write_video(frames, tmp_path / "dance.mp4", fps, audio=music, sr=sr)
    info = render.video_info(path)
    assert info["video"] == "h264" and info["audio"] == "aac"
    assert (info["width"], info["height"]) == (W, H)
    assert info["duration_s"] == pytest.approx(1.5, abs=0.1)
    assert _decoded_audio_seconds(path) == pytest.approx(1.5, abs=0.1)
    n = sum(1 for _ in list(imageio_ffmpeg.read_frames(path))[1:])
    assert n == 45
    assert [p.name for p in tmp_path.iterdir()] == ["dance.mp4"]                     # no temp left


def test_mp4_from_audio_file_and_odd_size_without_audio(tmp_path):
    import soundfile as sf
    sf.write(tmp_path / "music.wav", np.zeros(8000 * 3, np.float32) + 0.01, 8000)
    frames = np.zeros((20, 61, 81, 3), np.uint8) + 128
    p = render.write_video(frames, tmp_path / "a.mp4", 10, audio=tmp_path / "music.wav")
    assert _decoded_audio_seconds(p) == pytest.approx(2.0, abs=0.1)
    q = render.write_video(frames, tmp_path / "b.mp4", 10)
    info = render.video_info(q)
    assert info["audio"] is None and (info["width"], info["height"]) == (82, 62)


def test_failed_video_leaves_nothing(tmp_path):
    with pytest.raises(DataError, match="uint8"):
        render.write_video(np.zeros((3, 8, 8, 3), np.float32), tmp_path / "x.mp4", 30)
    with pytest.raises(DataError, match="sr"):
        render.write_video(np.zeros((3, 8, 8, 3), np.uint8), tmp_path / "x.mp4", 30,
                           audio=np.zeros(100))
    with pytest.raises(DataError, match="no_such.wav"):
        render.write_video(np.zeros((3, 8, 8, 3), np.uint8), tmp_path / "x.mp4", 30,
                           audio=tmp_path / "no_such.wav")
    assert list(tmp_path.iterdir()) == []


def test_gif(tmp_path):
    from PIL import Image
    j = rest_joints(6)
    j[:, 20:, 1] += np.linspace(0, 0.5, 6)[:, None]   # the wrists and hands rise: 6 distinct frames
    frames = render.render_frames(j, 80, 60)
    path = render.write_video(frames, tmp_path / "d.gif", 10)
    im = Image.open(path)
    assert im.format == "GIF" and im.n_frames == 6 and im.size == (80, 60)
    assert im.info["duration"] == 100


def test_contact_sheet_png(real_motion, tmp_path):
    import imageio.v3 as iio
    sheet = render.contact_sheet(real_motion, n=6, path=tmp_path / "sheet.png", cols=3, width=W,
                                 height=H)
    assert sheet.shape == (2 * H, 3 * W, 3)
    np.testing.assert_array_equal(iio.imread(tmp_path / "sheet.png"), sheet)
    for k in range(6):
        tile = sheet[(k // 3) * H:(k // 3 + 1) * H, (k % 3) * W:(k % 3 + 1) * W]
        blue, orange = body_masks(tile)
        assert blue.mean() > 0.005 and orange.mean() > 0.005


def test_long_renders_show_progress(monkeypatch):
    seen = []
    real_track = render.frames.track

    def spy(it, progress=None, **kw):
        seen.append(progress)
        return real_track(it, False)

    monkeypatch.setattr(render.frames, "track", spy)
    render.render_frames(rest_joints(3), 32, 24)
    render.render_frames(rest_joints(render.PROGRESS_MIN_FRAMES + 1), 16, 16)
    assert seen == [False, None]       # None: on unless MRD_PROGRESS=0 / CI


def test_plot_skeleton_with_names():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ax = render.plot_skeleton(rest_joints()[0], names=True, title="SMPL rest pose")
    assert len(ax.texts) == 24 and ax.get_title() == "SMPL rest pose"
    assert len(ax.lines) >= len(SMPL24.parents) - 1
    plt.close(ax.figure)


def test_render_cli_gif_png_and_edge_pickle(real_paths, tmp_path, capsys):
    import argparse

    from mrdlib import export
    from mrdlib.cli import render as render_cli
    from mrdlib.data import aistpp

    parser = argparse.ArgumentParser()
    render_cli.add_render_parser(parser.add_subparsers())
    gif = tmp_path / "dance.gif"
    args = parser.parse_args(["render", real_paths[0], "--out", str(gif), "--seconds", "0.5",
                              "--width", "80", "--height", "60", "--fps", "10"])
    assert args.func(args) == 0
    assert "wrote" in capsys.readouterr().out and gif.stat().st_size > 0
    edge = export.write_edge_pickle(tmp_path / "edge.pkl",
                                    aistpp.load_motion(real_paths[0]).crop(0, 60))
    assert render_cli.load_any_motion(edge).fps == 30
    png = tmp_path / "sheet.png"
    args = parser.parse_args(["render", edge, "--out", str(png), "--frames", "2", "--width", "80",
                              "--height", "60"])
    assert args.func(args) == 0 and png.stat().st_size > 0
    with pytest.raises(DataError, match="expected a .mp4, .gif or .png"):
        bad = parser.parse_args(["render", edge, "--out", str(tmp_path / "x.avi")])
        bad.func(bad)
    with pytest.raises(DataError, match="not found"):
        render_cli.load_any_motion(tmp_path / "missing.pkl")
