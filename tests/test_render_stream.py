"""mrdlib.render streaming and determinism: ``iter_frames`` / ``iter_panels`` give the pixels of
``render_frames`` / ``render_panels`` (and of a hand-written loop over the renderer, the way they
were drawn before streaming), both panels of a frame in one pass; ``write_video`` encodes any
iterable of frames without holding them, feeds ffmpeg the same bytes as from an array, and leaves
nothing when the frames raise; the same input gives the same MP4, GIF and PNG bytes, also in
another process that sees fewer CPUs."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import tracemalloc

import numpy as np
import pytest

from mrdlib import render
from mrdlib.errors import DataError
from mrdlib.render import frames as rframes
from mrdlib.render import video as rvideo
from mrdlib.render.scene import (
    RenderConfig,
    as_joints,
    camera_poses,
    floor_height_of,
    follow_targets,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
W, H = 96, 72
TITLES = ["stage 1", "stage 2"]


@pytest.fixture(scope="module")
def clip(real_paths):
    """40 frames of a real AIST++ dance at 30 fps."""
    from mrdlib.data import aistpp
    return aistpp.load_motion(real_paths[0]).resample(30).crop(0, 40)


# ---- an independent reference: how render_panels drew before streaming ------------------------

def reference_frames(motion, width, height, view="front", fps=None) -> np.ndarray:
    """render_frames as a full pass straight over the renderer (the pre-streaming code)."""
    from mrdlib.render.mpl import MplBodyRenderer
    j = as_joints(motion)
    rate = fps or getattr(motion, "fps", 30.0)
    cfg = RenderConfig(width=width, height=height)
    views = list(view) if isinstance(view, list) else [view]
    floor = floor_height_of(j)
    targets = follow_targets(j, rate, cfg, floor)
    cams = [camera_poses(targets, cfg, v) for v in views]
    r = rframes._renderer(cfg)
    out = np.empty((len(j), height, width * len(views), 3), np.uint8)
    for t in range(len(j)):
        for k, v in enumerate(views):
            img = (r.render(j[t], v, targets[t], floor) if isinstance(r, MplBodyRenderer)
                   else r.render(j[t], cams[k][t], targets[t], floor))
            out[t, :, k * width:(k + 1) * width] = img
    return out


def reference_title(frames: np.ndarray, text: str) -> np.ndarray:
    """The pre-streaming title: drawn on frame 0's top band, changed pixels pasted on all."""
    from PIL import Image, ImageDraw, ImageFont
    h, w = frames.shape[1:3]
    size = max(10, h // 16)
    font = ImageFont.load_default(size=size)
    band = np.asarray(frames[0, : size + 8]).copy()
    img = Image.fromarray(band)
    draw = ImageDraw.Draw(img)
    draw.text(((w - draw.textlength(text, font=font)) / 2, 3), text, fill=(30, 30, 35),
              font=font)
    band = np.asarray(img)
    out = frames.copy()
    mask = np.any(band != np.asarray(frames[0, : size + 8]), axis=-1)
    out[:, : size + 8][:, mask] = band[mask]
    return out


def reference_panels(motions, titles, width, height) -> np.ndarray:
    panels = [reference_frames(m, width, height) for m in motions]
    n = max(len(p) for p in panels)
    panels = [np.concatenate([p, np.repeat(p[-1:], n - len(p), axis=0)]) for p in panels]
    return np.concatenate([reference_title(p, t) for p, t in zip(panels, titles)], axis=2)


# ---- streamed frames ---------------------------------------------------------------------------

@pytest.mark.parametrize("chunk", [1024, 7])
def test_streamed_panels_equal_the_array_path_and_the_old_two_pass_drawing(clip, monkeypatch,
                                                                         chunk):
    monkeypatch.setattr(rframes, "FK_CHUNK", chunk)      # 7: FK and cameras in 6 chunks
    motions = [clip, clip.crop(3, 25)]                   # the second holds its last frame
    stream = render.iter_panels(motions, TITLES, W, H)
    assert len(stream) == 40 and stream.shape == (40, H, 2 * W, 3)
    streamed = list(stream)
    assert len(streamed) == 40
    assert all(f.shape == (H, 2 * W, 3) and f.dtype == np.uint8 for f in streamed)
    array = render.render_panels(motions, TITLES, W, H)
    np.testing.assert_array_equal(np.stack(streamed), array)
    reference = reference_panels(motions, TITLES, W, H)
    np.testing.assert_array_equal(array, reference)                  # titles included
    plain = render.render_panels(motions, None, W, H)
    assert (plain[:, :24] != array[:, :24]).any()                    # the titles are there
    np.testing.assert_array_equal(np.stack(list(stream)), array)     # iterating again: same


@pytest.mark.parametrize("chunk", [1024, 4])
def test_iter_frames_equals_render_frames_with_views(clip, monkeypatch, chunk):
    monkeypatch.setattr(rframes, "FK_CHUNK", chunk)
    views = ["front", "side", (45.0, 30.0)]
    short = clip.crop(0, 9)
    streamed = np.stack(list(render.iter_frames(short, 48, 36, view=views)))
    np.testing.assert_array_equal(streamed, render.render_frames(short, 48, 36, view=views))
    np.testing.assert_array_equal(streamed, reference_frames(short, 48, 36, views))
    joints = short.joints()                                          # an array, not a Motion
    np.testing.assert_array_equal(np.stack(list(render.iter_frames(joints, 48, 36, view=views))),
                                  streamed)


def test_panels_are_drawn_once_per_frame_in_one_pass(clip, monkeypatch):
    calls = []
    real_draw = rframes._draw

    def spy(dance, t):
        calls.append((dance, t))
        return real_draw(dance, t)

    monkeypatch.setattr(rframes, "_draw", spy)
    stream = render.iter_panels([clip.crop(0, 6), clip.crop(0, 4)], TITLES, 32, 24)
    assert calls == []                                   # nothing drawn before it is iterated
    panel = {}
    for t, frame in enumerate(stream):
        done = [(panel.setdefault(d, len(panel)), s) for d, s in calls]
        # frame t is out: exactly the frames up to t, panel 1 then panel 2, frame after frame
        assert done == [(k, s) for s in range(t + 1) for k in (0, 1) if s < (6, 4)[k]]
    assert len(calls) == 6 + 4                           # each frame of each panel drawn once
    render.render_panels([clip.crop(0, 6), clip.crop(0, 4)], TITLES, 32, 24)
    assert len(calls) == 2 * (6 + 4)                     # the array path: the same single pass


def test_stream_arguments_are_checked_before_any_frame(clip):
    with pytest.raises(DataError, match="titles"):
        render.iter_panels([clip, clip], titles=["one"])
    with pytest.raises(DataError, match="at least one motion"):
        render.iter_panels([])
    with pytest.raises(DataError, match="view"):
        render.iter_frames(clip, 32, 24, view="above")
    bad = clip.joints().copy()
    bad[5, 3, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        render.iter_frames(bad)


# ---- write_video from a stream -----------------------------------------------------------------

def _decoded_frames(path: str) -> np.ndarray:
    import imageio_ffmpeg
    gen = imageio_ffmpeg.read_frames(path)
    meta = next(gen)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])


def test_write_video_from_a_generator(clip, tmp_path):
    stream = render.iter_panels([clip, clip.crop(0, 30)], TITLES, W, H)
    gen = (f for f in stream)                            # a bare generator: no len
    assert not hasattr(gen, "__len__")
    sr = 8000
    music = 0.2 * np.sin(2 * np.pi * 330 * np.arange(3 * sr) / sr)
    path = render.write_video(gen, tmp_path / "dance.mp4", 30, audio=music, sr=sr)
    info = render.video_info(path)
    assert info["video"] == "h264" and info["audio"] == "aac"
    assert (info["width"], info["height"], info["fps"]) == (2 * W, H, 30.0)
    assert info["duration_s"] == pytest.approx(40 / 30, abs=0.05)
    assert len(_decoded_frames(path)) == 40
    q = render.write_video(iter(list(stream)), tmp_path / "n.mp4", 30, n_frames=40)
    assert len(_decoded_frames(q)) == 40 and render.video_info(q)["audio"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance.mp4", "n.mp4"]


class _Tee:
    """A stdin that records what is written to ffmpeg."""

    def __init__(self, raw, sink: list):
        self.raw, self.sink = raw, sink

    def write(self, data):
        self.sink.append(bytes(data))
        return self.raw.write(data)

    def close(self):
        self.raw.close()


@pytest.fixture
def ffmpeg_stdin(monkeypatch):
    """Bytes fed to each ffmpeg started by write_video: a list per process."""
    fed = []
    real = subprocess.Popen

    class Spy(real):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            if self.stdin is not None:
                fed.append([])
                self.stdin = _Tee(self.stdin, fed[-1])

    monkeypatch.setattr(rvideo.subprocess, "Popen", Spy)
    return fed


def test_stream_feeds_ffmpeg_the_bytes_of_the_array_and_makes_the_same_file(clip, tmp_path,
                                                                          ffmpeg_stdin):
    motions = [clip.crop(0, 20), clip.crop(5, 20)]
    array = render.render_panels(motions, TITLES, 50, 37)            # odd: padded to 100 x 38
    sr = 8000
    music = 0.2 * np.sin(2 * np.pi * 330 * np.arange(2 * sr) / sr)
    a = render.write_video(array, tmp_path / "a.mp4", 30, audio=music, sr=sr)
    b = render.write_video(render.iter_panels(motions, TITLES, 50, 37), tmp_path / "b.mp4", 30,
                           audio=music, sr=sr)
    c = render.write_video((f for f in render.iter_panels(motions, TITLES, 50, 37)),
                           tmp_path / "c.mp4", 30, audio=music, sr=sr)
    assert len(ffmpeg_stdin) == 3                                    # one encoder per video
    raw = [b"".join(chunks) for chunks in ffmpeg_stdin]
    padded = np.pad(array, ((0, 0), (0, 1), (0, 0), (0, 0)), mode="edge")
    assert raw[0] == padded.tobytes()
    assert raw[1] == raw[0] and raw[2] == raw[0]
    assert all(len(chunks) == 20 for chunks in ffmpeg_stdin)         # frame by frame
    data = [open(p, "rb").read() for p in (a, b, c)]
    assert data[1] == data[0] and data[2] == data[0]
    decoded = _decoded_frames(b)
    assert decoded.shape == (20, 38, 100, 3)


def test_frames_stream_in_bounded_memory(clip, tmp_path):
    frames = 240
    frame_bytes = 120 * 160 * 3

    def gen():
        for t in range(frames):
            yield np.full((120, 160, 3), t % 256, np.uint8)

    tracemalloc.start()
    try:
        render.write_video(gen(), tmp_path / "g.mp4", 30, n_frames=frames)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8 * frame_bytes, f"{peak / frame_bytes:.0f} frames held"   # not 240
    long = render.iter_panels([clip, clip], TITLES, 80, 60)
    list(render.iter_panels([clip.crop(0, 2)] * 2, TITLES, 80, 60))       # warm the renderer
    tracemalloc.start()
    try:
        render.write_video(long, tmp_path / "p.mp4", 30)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 10 * (60 * 160 * 3), f"{peak / (60 * 160 * 3):.0f} frames held"   # not 40


# ---- a failing stream leaves nothing -----------------------------------------------------------

@pytest.mark.parametrize("name, audio", [("x.mp4", False), ("x.mp4", True), ("x.gif", False)])
def test_a_stream_that_raises_leaves_no_file_and_no_temp(tmp_path, monkeypatch, name, audio):
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    out.mkdir()
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))   # where write_video's work folder goes
    procs = []
    real = subprocess.Popen

    class Spy(real):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            procs.append(self)

    monkeypatch.setattr(rvideo.subprocess, "Popen", Spy)

    def broken():
        for t in range(12):
            if t == 7:
                raise RuntimeError("renderer crashed at frame 7")
            yield np.full((24, 32, 3), 20 * t, np.uint8)

    sr = 8000
    kwargs = dict(audio=np.zeros(sr, np.float32), sr=sr) if audio else {}
    with pytest.raises(RuntimeError, match="frame 7"):
        render.write_video(broken(), out / name, 10, **kwargs)
    assert list(out.iterdir()) == [] and list(tmp.iterdir()) == []
    assert all(p.poll() is not None for p in procs)      # ffmpeg stopped, not left running
    assert len(procs) == (0 if name.endswith(".gif") else 1)


def test_bad_frames_in_a_stream_are_refused_and_leave_nothing(tmp_path):
    def mixed():
        yield np.zeros((24, 32, 3), np.uint8)
        yield np.zeros((24, 30, 3), np.uint8)

    with pytest.raises(DataError, match=r"frames\[1\].*\(24, 32, 3\)"):
        render.write_video(mixed(), tmp_path / "a.mp4", 10)
    with pytest.raises(DataError, match="uint8"):
        render.write_video(iter([np.zeros((24, 32, 3), np.float32)]), tmp_path / "b.mp4", 10)
    with pytest.raises(DataError, match="at least one frame"):
        render.write_video(iter([]), tmp_path / "c.mp4", 10)
    with pytest.raises(DataError, match="expected 5 frames, found 3"):
        render.write_video(iter([np.zeros((8, 8, 3), np.uint8)] * 3), tmp_path / "d.mp4", 10,
                           n_frames=5)
    with pytest.raises(DataError, match="n_frames"):
        render.write_video(np.zeros((3, 8, 8, 3), np.uint8), tmp_path / "e.mp4", 10, n_frames=4)
    assert list(tmp_path.iterdir()) == []


# ---- the same input gives the same bytes -------------------------------------------------------

def test_gl_scene_draws_meshes_and_sums_lights_in_a_fixed_order():
    """pyrender's node sets iterate by object address: the draw order (and the order the shader
    adds the lights) changed between runs, and with it a few pixels. A fresh renderer's nodes
    must come in an order fixed by their content."""
    if render.backend() == "matplotlib":
        pytest.skip("no GL here")
    for size in (40, 44):                                # two fresh renderers, two scenes
        scene = rframes._renderer(RenderConfig(width=size, height=32)).scene
        for nodes in (scene.mesh_nodes, scene.directional_light_nodes, scene.light_nodes):
            keys = [rframes._node_key(n) for n in nodes]
            assert len(keys) >= 2 and keys == sorted(keys)
        assert len(scene.mesh_nodes) == len({rframes._node_key(n) for n in scene.mesh_nodes})


WRITE_ALL = """
import sys
import numpy as np
from mrdlib import render
from mrdlib.data import aistpp
out = sys.argv[1]
m = aistpp.load_motion(sys.argv[2]).resample(30).crop(0, 45)
sr = 8000
music = 0.2 * np.sin(2 * np.pi * 330 * np.arange(2 * sr) / sr)
render.write_video(render.iter_panels([m, m.crop(4, 40)], ["stage 1", "stage 2"], 160, 120),
                   out + "/dance.mp4", 30, audio=music, sr=sr)
render.write_video(render.iter_frames(m.crop(0, 8), 80, 60), out + "/dance.gif", 10)
render.contact_sheet(m, n=4, path=out + "/sheet.png", width=120, height=90)
print(render.backend())
"""


def _write_all(folder, motion_path, one_cpu: bool) -> dict:
    folder.mkdir()
    pre = None
    if one_cpu:
        cpu = min(os.sched_getaffinity(0))
        pre = lambda: os.sched_setaffinity(0, {cpu})  # noqa: E731  (x264/llvmpipe see 1 CPU)
    out = subprocess.run([sys.executable, "-c", WRITE_ALL, str(folder), motion_path],
                         capture_output=True, text=True, cwd=ROOT, timeout=300, preexec_fn=pre)
    assert out.returncode == 0, out.stderr
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs Linux CPU affinity")
def test_same_input_same_bytes_in_two_processes(real_paths, tmp_path):
    """MP4 (with music), GIF and PNG written twice, by two processes, the second seeing one CPU
    (x264's default thread count follows the CPUs): the same bytes."""
    first = _write_all(tmp_path / "a", real_paths[0], one_cpu=False)
    second = _write_all(tmp_path / "b", real_paths[0], one_cpu=len(os.sched_getaffinity(0)) > 1)
    assert sorted(first) == ["dance.gif", "dance.mp4", "sheet.png"]
    for name in first:
        assert first[name] == second[name], f"{name} differs between two identical runs"
    mp4 = first["dance.mp4"]
    assert b"threads=1 " in mp4                          # x264's settings, written in the file
    assert b"Lavf" not in mp4 and b"Lavc" not in mp4     # no ffmpeg version strings (bitexact)


def test_same_bytes_twice_in_one_process_and_no_metadata(clip, tmp_path):
    song = tmp_path / "song.mka"                         # a song with tags of its own
    subprocess.run([render.ffmpeg_exe(), "-v", "error", "-f", "lavfi", "-i",
                    "sine=frequency=300:duration=1", "-metadata", "title=mrd-song-title",
                    "-metadata:s:a:0", "title=mrd-track-title", "-c:a", "pcm_s16le", str(song)],
                   check=True)
    data = []
    for k in range(2):
        folder = tmp_path / f"run{k}"
        mp4 = render.write_video(render.iter_frames(clip.crop(0, 15), 64, 48), folder / "d.mp4",
                                 30, audio=song)
        gif = render.write_video(render.render_frames(clip.crop(0, 5), 48, 36), folder / "d.gif",
                                 10)
        render.contact_sheet(clip, n=3, path=folder / "s.png", width=64, height=48)
        data.append([open(p, "rb").read() for p in (mp4, gif, folder / "s.png")])
    assert data[0] == data[1]
    assert b"mrd-song-title" not in data[0][0]           # the song's tags are not copied
    assert b"mrd-track-title" not in data[0][0]
    png = data[0][2]
    chunks, i = [], 8
    while i < len(png):                                  # PNG: only image chunks, no text/time
        n = int.from_bytes(png[i:i + 4], "big")
        chunks.append(png[i + 4:i + 8])
        i += 12 + n
    assert set(chunks) == {b"IHDR", b"IDAT", b"IEND"}, chunks
    assert hashlib.sha256(render.gif_bytes(iter(render.render_frames(clip.crop(0, 5), 48, 36)),
                                           10)).digest() == hashlib.sha256(data[0][1]).digest()
