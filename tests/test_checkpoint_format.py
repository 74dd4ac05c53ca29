"""Format stability: checkpoints written by earlier code (tests/fixtures/checkpoints) load and act identically."""

import json
import shutil
from pathlib import Path

import pytest
import torch

from lerobot_latentfb.configuration_latentfb import FORMAT_VERSION, HEADS
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import load_policy

FIXTURES = Path(__file__).parent / "fixtures" / "checkpoints"
VERSIONS = sorted(p for p in FIXTURES.iterdir() if p.is_dir())


def act(path: Path, observations: torch.Tensor) -> torch.Tensor:
    loaded = load_policy("fixture", path, FetchPushEnvConfig(render_mode=None), device="cpu")
    return loaded.postprocessor(loaded.policy.select_action(loaded.preprocessor({"observation.state": observations})))


def test_there_is_a_fixture_of_the_current_format_for_every_head():
    current = FIXTURES / f"v{FORMAT_VERSION}"
    assert {p.name for p in current.iterdir() if p.is_dir()} == set(HEADS)
    assert json.loads((current / "latentfb" / "config.json").read_text())["format_version"] == FORMAT_VERSION


@pytest.mark.parametrize("version", VERSIONS, ids=lambda p: p.name)
@pytest.mark.parametrize("head", HEADS)
def test_old_checkpoints_load_and_act_identically(version, head):
    expected = json.loads((version / "expected.json").read_text())
    observations = torch.tensor(expected["observations"])
    torch.testing.assert_close(act(version / head, observations), torch.tensor(expected["actions"][head]),
                               atol=1e-6, rtol=1e-5)  # fmt: skip


def test_a_checkpoint_without_a_format_version_is_format_1(tmp_path):
    ckpt = shutil.copytree(FIXTURES / "v1" / "mdn", tmp_path / "mdn")
    config = json.loads((ckpt / "config.json").read_text())
    del config["format_version"]  # as written before the field existed
    (ckpt / "config.json").write_text(json.dumps(config))
    expected = json.loads((FIXTURES / "v1" / "expected.json").read_text())
    torch.testing.assert_close(act(ckpt, torch.tensor(expected["observations"])),
                               torch.tensor(expected["actions"]["mdn"]), atol=1e-6, rtol=1e-5)  # fmt: skip


def test_a_newer_format_gives_a_clear_error(tmp_path):
    ckpt = shutil.copytree(FIXTURES / f"v{FORMAT_VERSION}" / "latentfb", tmp_path / "latentfb")
    config = json.loads((ckpt / "config.json").read_text())
    config["format_version"] = FORMAT_VERSION + 1
    (ckpt / "config.json").write_text(json.dumps(config))
    with pytest.raises(LatentFBError, match="format_version.*release that wrote it"):
        act(ckpt, torch.zeros(1, 28))
