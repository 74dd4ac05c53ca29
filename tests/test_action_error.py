"""Where the held-out action error comes from (`evaluation.action_error`): against the trainer's own held-out
action error and a float64 numpy reference of the MDN head."""

import numpy as np
import pytest
import torch
from conftest import small_config
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.action_error import action_error_sources
from lerobot_latentfb.evaluation.latents import preprocessed_batches, read_frames
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.training import held_out_metrics, normalised_frames, train_in_memory


@pytest.fixture(scope="module")
def trained(switching_dataset, tmp_path_factory):
    """Each head after 60 steps on the switching system (loaded as the analyses load it), and the dataset."""
    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    out = tmp_path_factory.mktemp("action_error")
    paths = {head: train_in_memory(small_config(head, **settings), dataset, 60, 32, 0, out / head, progress=False)
             for head, settings in (("mdn", {}), ("bc", {}), ("latentfb", {"sample_latent": True}))}  # fmt: skip
    return {head: load_policy(head, path, None, "cpu") for head, path in paths.items()}, dataset


def test_executed_is_the_trainers_held_out_action_error(trained):
    """The same number as the plateau trainer's `val_action_mse` (its own frame loader) for the deterministic heads."""
    loaded, dataset = trained
    for head in ("mdn", "bc"):
        frames = normalised_frames(dataset, loaded[head].preprocessor)
        expected = held_out_metrics(loaded[head].policy, frames)["val_action_mse"]
        assert action_error_sources(loaded[head], dataset)["executed"] == pytest.approx(expected, rel=1e-5)
    assert set(action_error_sources(loaded["bc"], dataset)) == {"executed"}  # BC has no skills


def test_skill_sources_match_a_float64_reference_of_the_mdn_head(trained):
    loaded, dataset = trained
    policy = loaded["mdn"].policy
    head = policy.acting.head
    c, a = head.n_skills, head.action_dim
    p = {k: v.detach().double().numpy() for k, v in head.state_dict().items()}
    hs, targets = [], []
    for batch in preprocessed_batches(loaded["mdn"], read_frames(policy.config, dataset)):
        hs.append(policy.acting.features(batch)[1].detach().double().numpy())
        targets.append(batch[ACTION].double().numpy())
    h, u = np.concatenate(hs), np.concatenate(targets)
    z = h @ p["encoder.weight"].T + p["encoder.bias"]
    logits = z @ p["switcher.weight"].T + p["switcher.bias"]
    prior = np.exp(logits - logits.max(1, keepdims=True))
    prior /= prior.sum(1, keepdims=True)
    means = (z @ p["means.weight"].T + p["means.bias"]).reshape(-1, c, a)
    stds = np.logaddexp(0.0, (z @ p["action_std.weight"].T + p["action_std.bias"]).reshape(-1, c, a))
    stds += policy.config.action_std_floor
    log_lik = (-0.5 * ((u[:, None] - means) / stds) ** 2 - np.log(stds)).sum(-1)  # constants cancel in the argmax
    per_skill = ((means - u[:, None]) ** 2).mean(-1)
    chosen = prior.argmax(1)
    mixture = (prior[..., None] * means).sum(1)
    got = action_error_sources(loaded["mdn"], dataset)
    assert got["mean_latent"] == pytest.approx(per_skill[np.arange(len(z)), chosen].mean(), rel=1e-5)
    assert got["executed"] == pytest.approx(got["mean_latent"], rel=1e-6)  # z = μ(o) is what mdn executes
    assert got["nearest_skill"] == pytest.approx(per_skill.min(1).mean(), rel=1e-5)
    assert got["mixture_mean"] == pytest.approx(((mixture - u) ** 2).mean(), rel=1e-5)
    assert got["switch_agreement"] == pytest.approx(((np.log(prior) + log_lik).argmax(1) == chosen).mean())
    assert got["nearest_skill"] < got["mean_latent"]  # the nearest component is never worse than the chosen one


def test_a_sampling_latentfb_is_scored_on_one_seeded_draw(trained):
    loaded, dataset = trained
    first, again = (action_error_sources(loaded["latentfb"], dataset) for _ in range(2))
    assert first == again  # one seeded draw of z ~ q(z|o): a rerun gives the same numbers
    assert first["executed"] != first["mean_latent"]  # the sampled z executes another action than μ(o)
    torch.manual_seed(0)
    assert action_error_sources(loaded["latentfb"], dataset, seed=1)["executed"] != first["executed"]


def test_the_pi_controller_is_refused(switching_dataset, tmp_path):
    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    path = train_in_memory(small_config("mdn_fb", controller="pi", integral_window=3), dataset, 2, 8, 0, tmp_path,
                           progress=False)  # fmt: skip
    with pytest.raises(LatentFBError, match="policy.controller: expected the P law.*found pi.*controller=p checkpoint"):
        action_error_sources(load_policy("pi", path, None, "cpu"), dataset)
