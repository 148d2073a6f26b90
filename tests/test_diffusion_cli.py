"""``mrd train diffusion`` argument parsing (mrdlib.diffusion.cli)."""
import argparse

import pytest

from mrdlib.cli.train_diffusion import add_train_diffusion_parser, cmd_train_diffusion
from mrdlib.errors import DataError


def _parser():
    p = argparse.ArgumentParser()
    add_train_diffusion_parser(p.add_subparsers(dest="model"))
    return p


def test_parser_options():
    a = _parser().parse_args(["diffusion", "--profile", "paper", "--data", "D", "--contrastive",
                              "C", "--steps", "7", "--no-retrieval", "--resume"])
    assert ((a.profile, a.data, a.contrastive, a.steps, a.no_retrieval, a.resume)
            == ("paper", "D", "C", 7, True, True))
    assert a.func is cmd_train_diffusion


def test_data_without_contrastive_model_is_refused():
    a = _parser().parse_args(["diffusion", "--data", "somewhere"])
    with pytest.raises(DataError, match="--contrastive"):
        cmd_train_diffusion(a)
