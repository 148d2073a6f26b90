"""The course's stage 2 depends on every one of its four fused conditions, and runs the timesteps
and guidance weights that docs/STAGE2.md states.

Threshold: on 32 held-out synthetic songs, nulling one condition moves the course output by
1.7 mm (the contrastive embedding, the weakest) to 6.9 mm (the music) of mean joint distance
(benchmarks/diffusion.py, ``condition_change_m``); a condition the model ignored would move it by
exactly 0. The test asks for a fifth of the weakest measured change."""
import importlib
import os

import numpy as np
import pytest

from mrdlib import profiles
from mrdlib.course.pipeline import MotionRAGDiff
from mrdlib.data.synth import make_song
from mrdlib.diffusion.fusion import CONDITIONS
from mrdlib.diffusion.sample import ddim_timesteps

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MIN_CHANGE_M = 0.0003           # metres of mean joint distance (see the module docstring)
refine_module = importlib.import_module("mrdlib.diffusion.refine")


@pytest.fixture(scope="module")
def pipe():
    return MotionRAGDiff.fit()


@pytest.fixture(scope="module")
def song():
    return make_song("LO", 8.0, seed=91)        # not in the course world (its seeds are 0..47)


def _stage2(pipe, song, **kw):
    return pipe.generate(song.audio, song.sr, stage=2, seed=3, progress=False, **kw).motion


def test_nulling_any_one_condition_changes_the_course_output(pipe, song):
    full = _stage2(pipe, song).joints()
    again = _stage2(pipe, song).joints()
    np.testing.assert_array_equal(full, again)           # deterministic: changes are the cause
    changes = {}
    for name in CONDITIONS:
        nulled = _stage2(pipe, song, nulled=(name,)).joints()
        changes[name] = float(np.linalg.norm(nulled - full, axis=-1).mean())
    assert all(v > MIN_CHANGE_M for v in changes.values()), changes


def test_the_refinement_moves_stage_1_but_keeps_its_layout(pipe, song):
    gen = pipe.generate(song.audio, song.sr, stage=2, seed=3, progress=False)
    dist = float(np.linalg.norm(gen.motion.joints() - gen.motion_mg.joints(), axis=-1).mean())
    assert 0.002 < dist < 0.10, dist       # metres: a real edit, not a new dance


def test_course_setting_runs_the_stated_timesteps_with_guidance_at_every_step(pipe, song,
                                                                              monkeypatch):
    calls = []
    real = refine_module.guided_x0

    def spy(denoiser, x_t, t, cond, uncond, weight):
        calls.append((int(t[0]), float(weight)))
        return real(denoiser, x_t, t, cond, uncond, weight)

    monkeypatch.setattr(refine_module, "guided_x0", spy)
    _stage2(pipe, song)
    course = profiles.Profile.tiny().refine
    ts = ddim_timesteps(pipe.profile.diffusion.n_train_steps, course.steps, course.strength)
    assert ts == [3, 0]
    assert [t for t, _ in calls[:len(ts)]] == ts              # first chunk of windows
    assert {w for _, w in calls} == {course.guidance} and course.guidance > 1.0
    doc = open(os.path.join(ROOT, "docs", "STAGE2.md")).read()
    assert "t = 3, 0" in doc and f"w = {course.guidance:g}" in doc
    assert f"T = {pipe.profile.diffusion.n_train_steps}" in doc


def test_an_unknown_condition_name_is_refused(pipe, song):
    from mrdlib.errors import DataError
    with pytest.raises(DataError, match="nulled: expected conditions among"):
        _stage2(pipe, song, nulled=("tempo",))
