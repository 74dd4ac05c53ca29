"""Every order in which LeRobot code builds or loads latentfb's processors either normalises every normalised feature
(a state of 5.0 goes in, (5.0 − mean) / std comes out; an action comes back as a · std + mean) or raises a
LatentFBError that names the fix. None builds a normaliser over no features, which LeRobot would run silently."""

import copy
import json
import shutil

import pytest
import torch
from conftest import HEADS, lerobot_train_switching
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline, make_default_pre_post_processors
from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
from lerobot.processor.rename_processor import rename_stats
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import PREPROCESSOR_FILE, config_of, load_policy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors

PRE, POST = PREPROCESSOR_FILE, "policy_postprocessor.json"


@pytest.fixture(scope="module")
def dataset(switching_dataset) -> LeRobotDataset:
    return LeRobotDataset("local/switching", root=switching_dataset)


@pytest.fixture(scope="module")
def trained(switching_dataset, tmp_path_factory):
    """A real lerobot-train checkpoint (4 steps) on the switching dataset."""
    return lerobot_train_switching(switching_dataset, tmp_path_factory.mktemp("train") / "run", 4) / "pretrained_model"


def expected(dataset: LeRobotDataset) -> tuple[torch.Tensor, torch.Tensor]:
    """What the dataset's own stats make of a state of 5.0 (normalised) and a normalised action of 1.0 (raw)."""
    s, a = dataset.meta.stats[OBS_STATE], dataset.meta.stats[ACTION]
    state = (5.0 - torch.as_tensor(s["mean"]).float()) / torch.as_tensor(s["std"]).float()
    return state, torch.as_tensor(a["mean"]).float() + torch.as_tensor(a["std"]).float()


def assert_normalises(pre: PolicyProcessorPipeline, post: PolicyProcessorPipeline, dataset: LeRobotDataset) -> None:
    state, action = expected(dataset)
    dim = state.shape[0]
    out = pre({OBS_STATE: torch.full((dim,), 5.0)})
    torch.testing.assert_close(out[OBS_STATE].squeeze(0), state)
    assert not torch.allclose(out[OBS_STATE], torch.full_like(out[OBS_STATE], 5.0))  # the state was normalised
    torch.testing.assert_close(post(torch.ones(1, action.shape[0])).squeeze(0), action)


@pytest.mark.parametrize("head", HEADS)
def test_processors_before_make_policy_raise_with_the_fix(head, dataset):
    # LeRobot's tests/policies/test_policies.py::test_policy: processors from a config make_policy has not filled yet
    config = make_policy_config("latentfb", head=head, device="cpu", push_to_hub=False)
    for stats in (None, dataset.meta.stats):
        with pytest.raises(LatentFBError, match="policy.input_features.*after make_policy") as error:
            make_pre_post_processors(config, dataset_stats=stats)
        assert "normalise nothing" in error.value.found
    make_policy(config, ds_meta=dataset.meta)  # the order that works: the features are set now
    assert_normalises(*make_pre_post_processors(config, dataset_stats=dataset.meta.stats), dataset)


def test_an_empty_normaliser_is_what_the_check_prevents(dataset):
    # LeRobot's own chain over a config without features: a state of 5.0 comes out as 5.0 (LeRobot #3674)
    config = make_policy_config("latentfb", device="cpu")
    pre, _ = make_default_pre_post_processors(config, dataset.meta.stats)
    dim = dataset.meta.features[OBS_STATE]["shape"][0]
    torch.testing.assert_close(pre({OBS_STATE: torch.full((dim,), 5.0)})[OBS_STATE], torch.full((1, dim), 5.0))


@pytest.mark.parametrize("head", HEADS)
def test_make_policy_first_then_saved_and_loaded(head, dataset, tmp_path):
    config = make_policy_config("latentfb", head=head, device="cpu")
    make_policy(config, ds_meta=dataset.meta)
    pre, post = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    assert_normalises(pre, post, dataset)
    pre.save_pretrained(tmp_path, config_filename=PRE)
    post.save_pretrained(tmp_path, config_filename=POST)
    loaded_pre = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename=PRE)
    loaded_post = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename=POST,
                                                          to_transition=policy_action_to_transition,
                                                          to_output=transition_to_policy_action)  # fmt: skip
    assert_normalises(loaded_pre, loaded_post, dataset)  # from_pretrained: the saved stats


def test_a_lerobot_train_checkpoint_normalises_as_lerobot_eval_and_the_robustness_tool_load_it(trained, dataset):
    # lerobot-eval --policy.path: the factory with the saved processors and lerobot-eval's overrides
    overrides = {"device_processor": {"device": "cpu"}, "rename_observations_processor": {"rename_map": {}}}
    config = config_of(trained)
    assert_normalises(*make_pre_post_processors(config, pretrained_path=str(trained),
                                                preprocessor_overrides=overrides), dataset)  # fmt: skip
    loaded = load_policy("run", trained, env_cfg=None)  # the one loader of latentfb-robustness and the analyses
    assert_normalises(loaded.preprocessor, loaded.postprocessor, dataset)


def test_a_checkpoint_whose_normaliser_holds_no_features_is_refused(trained, dataset, tmp_path):
    # processors built in LeRobot's processors-first order and saved: they would run, normalising nothing
    ckpt = tmp_path / "pretrained_model"
    shutil.copytree(trained, ckpt)
    empty = make_policy_config("latentfb", device="cpu")
    for pipeline, name in zip(make_default_pre_post_processors(empty, dataset.meta.stats), (PRE, POST), strict=True):
        pipeline.save_pretrained(ckpt, config_filename=name)
    assert json.loads((ckpt / PRE).read_text())["steps"]  # a real, loadable pipeline
    with pytest.raises(LatentFBError, match="normalizer_processor features of policy 'bad'.*'observation.state'"):
        load_policy("bad", ckpt, env_cfg=None)


def test_a_rename_map_that_leaves_a_normalised_key_without_stats_is_an_error(trained, dataset):
    # lerobot-train --policy.path=<ckpt> --rename_map: LeRobot rebuilds the saved normaliser with the dataset's
    # stats, keyed by the dataset's names, never calling our processor factory; make_policy hands the policy the same
    meta = copy.copy(dataset.meta)
    meta.stats = rename_stats(dataset.meta.stats, {OBS_STATE: "observation.joints"})
    config = config_of(trained)
    config.pretrained_path = trained
    with pytest.raises(LatentFBError, match=r"dataset_stats\['observation.state'\].*rename_map"):
        make_policy(config, ds_meta=meta, rename_map={"observation.joints": OBS_STATE})
    config = config_of(trained)
    config.pretrained_path = trained
    make_policy(config, ds_meta=dataset.meta)  # the dataset's own names: fine
