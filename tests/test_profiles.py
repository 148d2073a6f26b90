"""The Profile tree: one frozen set of every setting, checked for consistency, and the paper's
configuration run end to end (full sizes, one or two training steps, 10 s of dance, on the CPU)."""
import dataclasses

import numpy as np
import pytest

from mrdlib import profiles
from mrdlib.errors import MrdError
from mrdlib.profiles import Profile, RefineConfig, WorldConfig


def test_named_trees_hold_every_part_and_pass_their_check():
    for p in (Profile.tiny(), Profile.paper()):
        assert p.check() is p
        for part in ("world", "contrastive", "graph", "stage1", "diffusion", "diffusion_train",
                     "refine"):
            assert getattr(p, part) is not None
    tiny, paper = Profile.tiny(), Profile.paper()
    assert paper.stage1.top_k >= paper.diffusion.fusion.n_candidates == 5
    assert (paper.contrastive.music.kind == "spectrogram"
            and tiny.contrastive.music.kind == "features")
    assert paper.diffusion.denoiser.layers == 8 and paper.diffusion.n_train_steps == 1000
    assert paper.diffusion.sample_steps == 50 and paper.refine.strength == 1.0
    assert (tiny.world.n_songs, tiny.world.seconds) == (48, 10.0)
    assert tiny.refine == RefineConfig(strength=0.003, steps=2, guidance=3.0, guidance_start=3.0,
                                       eta=0.0, plant_feet=True)
    assert tiny.stage1.retime is not None and paper.stage1.retime is None   # ours / as printed
    assert not paper.refine.plant_feet
    assert tiny.diffusion.n_train_steps == 1000 and tiny.refine.smooth_frames == 0.0


def test_resolve_reads_a_name_the_environment_or_a_profile(monkeypatch):
    monkeypatch.delenv("MRD_PROFILE", raising=False)
    assert profiles.resolve().name == "tiny"
    monkeypatch.setenv("MRD_PROFILE", "paper")
    assert profiles.resolve().name == "paper"
    custom = Profile.tiny().replace(world=WorldConfig(6, 4.0))
    assert profiles.resolve(custom) is custom
    with pytest.raises(MrdError, match="expected one of .*found 'huge'"):
        profiles.resolve("huge")
    with pytest.raises(MrdError, match="found int"):
        profiles.resolve(3)


def test_check_rejects_trees_whose_parts_disagree():
    paper = Profile.paper()
    with pytest.raises(MrdError, match=r"top_k=4 .* K=5"):
        dataclasses.replace(paper, stage1=dataclasses.replace(paper.stage1, top_k=4)).check()
    tiny = Profile.tiny()
    short = dataclasses.replace(tiny.diffusion, window=30)
    with pytest.raises(MrdError, match="diffusion window \\(30 frames\\) is shorter"):
        tiny.replace(diffusion=short)
    with pytest.raises(MrdError, match="refine.strength"):
        tiny.replace(refine=RefineConfig(strength=0.0))
    with pytest.raises(MrdError, match="music_dim=30"):
        tiny.replace(diffusion=dataclasses.replace(
            tiny.diffusion, fusion=dataclasses.replace(tiny.diffusion.fusion, music_dim=30)))
    with pytest.raises(MrdError, match="graph: expected a GraphConfig, found dict"):
        dataclasses.replace(tiny, graph={}).check()


def test_refine_options_leave_the_models_defaults_to_the_model():
    assert RefineConfig().options() == {"strength": 1.0, "guidance_start": 0.0,
                                        "smooth_frames": 0.0, "plant_feet": False}
    assert RefineConfig(steps=3, guidance=2.0).options()["steps"] == 3


@pytest.fixture(scope="module")
def paper_quick(tmp_path_factory):
    """The paper's tree at full model sizes, on a small world with one or two training steps."""
    paper = Profile.paper()
    contrastive = paper.contrastive.replace(train={"epochs": 1, "batch_size": 16, "threads": 2},
                                            rvq={"epochs": 1, "batch_size": 16})
    train = dataclasses.replace(paper.diffusion_train, steps=2, batch_size=4, threads=2,
                                checkpoint_every=0)
    return paper.replace(world=WorldConfig(12, 12.0), contrastive=contrastive,
                         diffusion_train=train)


def test_paper_profile_generates_end_to_end_on_the_cpu(paper_quick, tmp_path, monkeypatch):
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.data.synth import make_song
    pipe = MotionRAGDiff.fit(profile=paper_quick)
    assert pipe.profile is paper_quick
    assert pipe.contrastive.music_input == "spectrogram"
    assert pipe.diffusion.cfg.denoiser.layers == 8 and pipe.diffusion.cfg.fusion.d == 512
    assert pipe.diffusion.cfg.fusion.n_candidates == 5
    song = make_song("BR", 10.0, seed=3)
    n_clips = len(pipe.graph)
    if n_clips >= 5:
        gen = pipe.generate(song.audio, song.sr, stage=2, seed=0, steps=3)
    else:      # the paper's strict Algorithm 1 floors keep few clips of a toy world
        with pytest.warns(UserWarning, match=f"found {n_clips} candidate clips .* takes 5"):
            gen = pipe.generate(song.audio, song.sr, stage=2, seed=0, steps=3)
    n = int(len(song.audio) * 30 // song.sr)
    assert len(gen.motion) == len(gen.motion_mg) == n == 300
    assert gen.stage1.candidates.shape[1] == min(5, n_clips)
    assert np.isfinite(gen.motion.joints()).all()
    assert not np.allclose(gen.motion.rotations, gen.motion_mg.rotations)   # stage 2 ran
    saved = pipe.save(tmp_path / "model")
    again = MotionRAGDiff.load(saved, profile=paper_quick)
    assert again.profile is paper_quick
    with pytest.raises(MrdError, match="made for profile 'paper'"):
        MotionRAGDiff.load(saved, profile="tiny")
