"""Stage 2's foot-contact clean-up (mrdlib.diffusion.contact): planted feet stay put, nothing
goes below the floor, and free feet are left alone."""
from __future__ import annotations

import numpy as np
import pytest

from mrdlib import metrics
from mrdlib.diffusion.contact import plant_feet, planted_mask
from mrdlib.errors import DataError
from mrdlib.motion import Motion

FPS = 30.0


def standing(T: int = 60) -> Motion:
    """A still body standing on the floor (lowest joint at y = 0)."""
    m = Motion(np.zeros((T, 24, 3)), np.tile([0.0, 0.9, 0.0], (T, 1)), FPS)
    return m.on_ground()


def test_a_sliding_refinement_of_a_planted_stance_is_pinned_back():
    ref = standing()
    slide = Motion(ref.rotations, ref.root + np.arange(len(ref))[:, None] * [0.01, 0, 0.005],
                   FPS)                                           # 0.34 m/s across the floor
    assert metrics.planted_foot_speed(slide.joints(), FPS) > 0.3
    fixed = plant_feet(slide, ref)
    assert metrics.planted_foot_speed(fixed.joints(), FPS) < 1e-9
    np.testing.assert_allclose(fixed.root, ref.root, atol=1e-9)  # the slide was all root


def test_feet_the_reference_lifts_are_not_pinned():
    ref = standing()
    lifted = Motion(ref.rotations, ref.root + [0, 0.3, 0], FPS)  # 30 cm up: nothing planted
    assert not planted_mask(lifted.joints(), FPS, floor=0.0).any()
    moving = Motion(ref.rotations, ref.root + np.arange(len(ref))[:, None] * [0.02, 0, 0], FPS)
    np.testing.assert_allclose(plant_feet(moving, lifted).root, moving.root)


def test_a_foot_through_the_floor_is_lifted_by_its_depth():
    ref = standing()
    sunk = Motion(ref.rotations, ref.root - [0, 0.05, 0], FPS)
    fixed = plant_feet(sunk, ref)
    assert metrics.below_floor_fraction(sunk.joints()) == 1.0
    assert metrics.below_floor_fraction(fixed.joints()) == 0.0
    assert fixed.joints()[..., 1].min() == pytest.approx(0.0, abs=1e-9)


def test_only_the_planted_frames_are_corrected():
    ref = standing(40)
    # Planted for frames 0-19, then the reference jumps 0.5 m up (free).
    root = ref.root.copy()
    root[20:, 1] += 0.5
    ref = Motion(ref.rotations, root, FPS)
    drift = Motion(ref.rotations, ref.root + np.arange(40)[:, None] * [0.01, 0, 0], FPS)
    fixed = plant_feet(drift, ref)
    steps = np.diff(fixed.root[:, 0])
    np.testing.assert_allclose(steps[:19], 0.0, atol=1e-9)     # pinned while planted
    np.testing.assert_allclose(steps[20:], 0.01, atol=1e-9)    # free flight keeps its motion


def test_lengths_must_agree():
    with pytest.raises(DataError, match="one length and fps"):
        plant_feet(standing(10), standing(12))


def test_a_foot_gliding_fast_in_the_reference_is_not_planted():
    ref = standing()
    glide = Motion(ref.rotations, ref.root + np.arange(len(ref))[:, None] * [0.05, 0, 0], FPS)
    assert not planted_mask(glide.joints(), FPS, floor=0.0).any()      # 1.5 m/s on the floor
    np.testing.assert_allclose(plant_feet(glide, glide).root, glide.root)
