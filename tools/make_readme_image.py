"""Regenerate docs/images/demo.png: ground truth | stage 1 | stage 2 on a held-out song, 4 moments.

    python tools/make_readme_image.py
"""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main() -> int:
    import numpy as np
    from PIL import Image

    from mrdlib import render
    from mrdlib.course.pipeline import MotionRAGDiff, course_world
    pipe = MotionRAGDiff.fit()
    song = course_world().split("test").items[0]
    gen = pipe.generate(song.audio, song.sr, stage=2, seed=0)
    n = len(gen.motion)
    gt = song.motion.crop(0, n)
    frames = render.render_panels([gt, gen.motion_mg, gen.motion],
                                  titles=["ground truth", "stage 1 (retrieval)",
                                          "stage 2 (refined)"],
                                  width=240, height=200)
    picks = np.linspace(30, n - 30, 3).astype(int)
    grid = np.concatenate([frames[i] for i in picks], axis=0)
    from mrdlib.io_utils import atomic_path
    out = os.path.join(ROOT, "docs", "images", "demo.png")
    with atomic_path(out) as tmp:
        Image.fromarray(grid).save(tmp, format="PNG", optimize=True)
    print(out, grid.shape)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
