"""Cameras and task strings: the vision backbone, the task table, the resize step and their errors."""

import json

import numpy as np
import pytest
import torch
from conftest import HEADS, small_config
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from test_bad_input import raises

from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors
from lerobot_latentfb.training import train_in_memory

TASKS = ["open the drawer", "close the drawer"]
# LIBERO's LeRobot layout (HuggingFaceVLA/libero): two cameras, an 8-d state, 7-d actions; tiny frames here.
LIBERO_CAMERAS = ("observation.images.image", "observation.images.image2")


def camera_config(head: str = "latentfb", size: int = 16, **overrides):
    features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, size, size)),
    }
    kwargs = dict(input_features=features, vision_backbone="small_cnn", image_feature_dim=8)
    return small_config(head, **{**kwargs, **overrides})


def camera_batch(n: int = 6, size: int = 16, tasks: list[str] | None = None) -> dict:
    batch = {"observation.state": torch.randn(n, 4), "observation.image": torch.rand(n, 3, size, size)}
    if tasks is not None:
        batch["task"] = [tasks[i % len(tasks)] for i in range(n)]
    return batch


@pytest.mark.parametrize("head", HEADS)
def test_camera_and_task_policy_trains_and_acts(head):
    torch.manual_seed(0)
    policy = LatentFBPolicy(camera_config(head, task_encoder="table", task_names=TASKS))
    batch = {**camera_batch(tasks=TASKS), "action": torch.randn(6, 3)}
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss)
    assert policy.model.images.project.weight.grad.abs().sum() > 0  # the camera is part of what the head sees
    assert policy.model.tasks.weight.grad.abs().sum() > 0
    action = policy.select_action(camera_batch(1, tasks=TASKS[1:]))
    assert action.shape == (1, 3) and torch.isfinite(action).all()


def test_recon_cameras_true_holds_the_state_and_detached_camera_features():
    policy = LatentFBPolicy(camera_config(recon_cameras=True))
    batch = camera_batch()
    target, trunk_input = policy.model.observation(batch["observation.state"], batch)
    assert target.shape == (6, 4 + 8) == (6, policy.config.obs_dim)
    assert torch.equal(target[:, :4], batch["observation.state"])
    assert not target.requires_grad and trunk_input.requires_grad  # the gradient stops at the target only
    assert policy.model.head.decoder[-1].out_features == 12


def test_recon_cameras_false_reconstructs_the_state_alone():
    """The decoder's target is the state; the trunk still reads the camera, and the recon term is the state's
    log-likelihood under the decoder (an independent computation of it)."""
    torch.manual_seed(0)
    policy = LatentFBPolicy(camera_config(recon_cameras=False))
    batch = {**camera_batch(), "action": torch.randn(6, 3)}
    target, trunk_input = policy.model.observation(batch["observation.state"], batch)
    assert torch.equal(target, batch["observation.state"]) and trunk_input.shape == (6, 4 + 8)
    head = policy.model.head
    assert head.decoder[-1].out_features == 4 == policy.config.recon_dim and policy.config.obs_dim == 12
    h = policy.model.backbone(trunk_input)
    mean, std = head.encode(h)
    torch.manual_seed(1)
    terms = head.loss(h, target, batch["action"])[1]
    torch.manual_seed(1)
    z = mean + std * torch.randn((head.n_samples, *mean.shape))  # the loss's reparameterised draw
    decoded, dec_std = head.decoder(z).double(), torch.nn.functional.softplus(head.decoder_raw_std).double() + 1e-4
    x = batch["observation.state"].double()
    expected = (-0.5 * ((x - decoded) / dec_std) ** 2 - dec_std.log() - 0.5 * np.log(2 * np.pi)).sum(-1).mean(0)
    torch.testing.assert_close(terms["recon"].double(), expected, rtol=1e-5, atol=1e-5)
    loss, _ = policy.forward(batch)
    loss.backward()
    assert policy.model.images.project.weight.grad.abs().sum() > 0  # the camera still shapes the action


def test_a_camera_checkpoint_from_before_recon_cameras_names_the_field_to_add(tmp_path):
    """Such a checkpoint's decoder reconstructs the camera features, and its config.json has no recon_cameras, which
    now reads as false: loading it says which field to add, and with it the checkpoint loads."""
    LatentFBPolicy(camera_config(recon_cameras=True)).save_pretrained(tmp_path)
    config = json.loads((tmp_path / "config.json").read_text())
    del config["recon_cameras"]
    (tmp_path / "config.json").write_text(json.dumps(config))
    with raises('add "recon_cameras": true'):
        LatentFBPolicy.from_pretrained(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({**config, "recon_cameras": True}))
    assert LatentFBPolicy.from_pretrained(tmp_path).config.recon_cameras


def test_state_only_policy_builds_no_camera_or_task_modules():
    policy = LatentFBPolicy(small_config())
    assert policy.model.images is None and policy.model.tasks is None
    assert not any(k.startswith(("model.images", "model.tasks")) for k in policy.state_dict())


def test_resnet_backbone_loads_local_weights_and_refuses_a_missing_file(tmp_path):
    import torchvision

    torch.manual_seed(1)
    resnet = torchvision.models.resnet18(weights=None)
    torch.save(resnet.state_dict(), tmp_path / "resnet18.pt")
    policy = LatentFBPolicy(
        camera_config(size=32, vision_backbone="resnet18", pretrained_backbone_weights=str(tmp_path / "resnet18.pt"))
    )
    assert torch.equal(policy.model.images.net[0].weight, resnet.conv1.weight)
    with raises("pretrained_backbone_weights.*local file"):
        LatentFBPolicy(camera_config(vision_backbone="resnet18", pretrained_backbone_weights="ResNet18_Weights"))


def test_camera_errors_missing_wrong_size_channels_last_and_dtype():
    policy = LatentFBPolicy(camera_config())
    with raises("observation.image.*camera"):
        policy.select_action({"observation.state": torch.randn(1, 4)})
    with raises("observation.image.*\\(B, 3, 16, 16\\).*resize"):
        policy.select_action(camera_batch(1, size=20))
    with raises("channels come first"):
        policy.select_action({**camera_batch(1), "observation.image": torch.rand(1, 16, 16, 3)})
    with raises("observation.image.*float32"):
        policy.select_action({**camera_batch(1), "observation.image": torch.zeros(1, 3, 16, 16, dtype=torch.uint8)})
    bad = camera_batch(1)
    bad["observation.image"][0, 0, 0, 0] = float("nan")
    with raises("observation.image.*finite"):
        policy.select_action(bad)


def test_task_errors_unknown_string_and_missing_task():
    policy = LatentFBPolicy(camera_config(task_encoder="table", task_names=TASKS))
    with raises("task.*open the drawer.*close the drawer"):  # the known tasks are listed
        policy.select_action(camera_batch(1, tasks=["wipe the table"]))
    with raises("task.*task string"):
        policy.select_action(camera_batch(1))


def test_table_without_dataset_tasks_is_an_error(tmp_path):
    features = {"observation.state": {"dtype": "float32", "shape": (4,), "names": None},
                "action": {"dtype": "float32", "shape": (3,), "names": None}}  # fmt: skip
    empty = LeRobotDataset.create("local/empty", 10, features, root=tmp_path / "empty", use_videos=False)
    assert empty.meta.tasks is None  # no frame recorded a task
    with raises("dataset.meta.tasks"):
        LatentFBPolicy(small_config(task_encoder="table"), dataset_meta=empty.meta)


def test_resize_step_resizes_every_camera_before_the_policy(tmp_path):
    cfg = camera_config(resize_shape=(16, 16), size=48)
    stats = {"observation.state": {"mean": torch.zeros(4), "std": torch.ones(4)},
             "action": {"mean": torch.zeros(3), "std": torch.ones(3)}}  # fmt: skip
    pre, _ = make_latentfb_pre_post_processors(cfg, stats)
    out = pre({"observation.state": torch.randn(4), "observation.image": torch.rand(3, 48, 48)})
    assert out["observation.image"].shape == (1, 3, 16, 16)
    pre.save_pretrained(tmp_path)  # LeRobot's own step: it round-trips through the saved processor
    saved = json.loads((tmp_path / "policy_preprocessor.json").read_text())
    assert any(s.get("registry_name") == "image_crop_resize_processor" for s in saved["steps"])
    policy = LatentFBPolicy(cfg)
    assert policy.select_action(out).shape == (1, 3)


def write_task_dataset(root, cameras: tuple[str, ...] = (), size: int = 32, n_episodes: int = 8, dims: tuple = (8, 7)):
    """Identical states in every task; the action is +1 in task 0 and −1 in task 1 (only the task tells)."""
    rng = np.random.default_rng(0)
    features = {
        "observation.state": {"dtype": "float32", "shape": (dims[0],), "names": None},
        "action": {"dtype": "float32", "shape": (dims[1],), "names": None},
        **{k: {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channel"]} for k in cameras},
    }
    dataset = LeRobotDataset.create("local/tasks", 10, features, root=root, use_videos=False)
    for episode in range(n_episodes):
        sign = 1.0 if episode % 2 == 0 else -1.0
        for _ in range(10):
            frame = {"observation.state": rng.normal(size=dims[0]).astype(np.float32),
                     "action": np.full(dims[1], sign, np.float32) + rng.normal(0, 0.1, dims[1]).astype(np.float32),
                     **{k: rng.integers(0, 255, (size, size, 3), dtype=np.uint8) for k in cameras}}  # fmt: skip
            dataset.add_frame({**frame, "task": TASKS[episode % 2]})
        dataset.save_episode()
    dataset.finalize()
    return LeRobotDataset("local/tasks", root=root)


def test_task_table_comes_from_the_dataset_and_conditions_the_action(tmp_path):
    dataset = write_task_dataset(tmp_path / "data")
    actions = {}
    for encoder in ("table", "none"):
        cfg = small_config("bc", state_dim=8, action_dim=7, task_encoder=encoder, optimizer_lr=3e-3)
        out = train_in_memory(cfg, dataset, 300, 64, 0, tmp_path / encoder, progress=False)
        saved = json.loads((out / "config.json").read_text())
        assert saved["task_names"] == (TASKS if encoder == "table" else [])
        policy = LatentFBPolicy.from_pretrained(out)
        pre, post = make_latentfb_pre_post_processors(policy.config, dataset.meta.stats)
        obs = {"observation.state": torch.zeros(8)}
        actions[encoder] = [post(policy.select_action(pre({**obs, "task": t}))).mean().item() for t in TASKS]
    assert actions["table"][0] > 0.5 and actions["table"][1] < -0.5  # the task string decides the sign
    assert abs(actions["none"][0] - actions["none"][1]) < 1e-6  # task-blind: one answer for both


def test_libero_layout_two_cameras_state_and_task(tmp_path):
    """A policy trained on LIBERO's feature layout runs on an env-sized frame through its saved processors."""
    dataset = write_task_dataset(tmp_path / "libero", cameras=LIBERO_CAMERAS, size=32, n_episodes=2)
    cfg = small_config("latentfb", vision_backbone="small_cnn", image_feature_dim=8, resize_shape=(16, 16),
                       task_encoder="table")  # fmt: skip
    out = train_in_memory(cfg, dataset, 20, 8, 0, tmp_path / "run", progress=False)
    policy = LatentFBPolicy.from_pretrained(out)
    assert policy.config.image_keys == list(LIBERO_CAMERAS) and policy.config.image_shape == (3, 16, 16)
    from lerobot.processor import PolicyProcessorPipeline

    pre = PolicyProcessorPipeline.from_pretrained(out, "policy_preprocessor.json")
    frame = {"observation.state": torch.randn(8), **{k: torch.rand(3, 32, 32) for k in LIBERO_CAMERAS}}
    assert policy.select_action(pre({**frame, "task": TASKS[0]})).shape == (1, 7)
    with raises("observation.images.image2.*camera"):
        policy.select_action(pre({"observation.state": torch.randn(8), LIBERO_CAMERAS[0]: torch.rand(3, 32, 32),
                                  "task": TASKS[0]}))  # fmt: skip


def test_image_noise_is_seeded_per_episode_and_stays_in_range():
    from lerobot_latentfb.evaluation.noise import ObservationNoiseStep

    step = ObservationNoiseStep({"observation.image": np.full((3, 1, 1), 0.2, np.float32)}, 1.0)  # per-channel std
    frames = torch.full((2, 3, 8, 8), 0.5)
    step.reseed([7, 8])
    first = step.observation({"observation.image": frames.clone()})["observation.image"]
    step.reseed([7, 8])
    again = step.observation({"observation.image": frames.clone()})["observation.image"]
    assert torch.equal(first, again) and not torch.equal(first[0], first[1])  # per episode seed, reproducible
    assert first.min() >= 0 and first.max() <= 1 and (first != 0.5).float().mean() > 0.9  # clamped to an image


def test_camera_policy_with_a_resize_checks_against_lerobots_480_metaworld_env(tmp_path):
    from lerobot.envs.configs import MetaworldEnv

    from lerobot_latentfb.evaluation.noise import load_reference_stats
    from lerobot_latentfb.evaluation.robustness import prepare_checkpoint

    root = tmp_path / "cam"
    dataset = write_task_dataset(root, cameras=("observation.image",), n_episodes=2, dims=(4, 4))
    env = MetaworldEnv(task="reach-v3")  # 480² frames; the policy was trained on 32²
    for resize, name in (((32, 32), "resizes"), (None, "fixed")):
        cfg = small_config("latentfb", state_dim=4, action_dim=4, vision_backbone="small_cnn", image_feature_dim=8,
                           resize_shape=resize)  # fmt: skip
        out = train_in_memory(cfg, dataset, 2, 8, 0, tmp_path / name, progress=False)
        if resize is None:
            with raises("observation.image.*env 'metaworld' to provide"):
                prepare_checkpoint(name, out, env, None, False)
            continue
        reference = load_reference_stats(root)
        _, _, stds, _ = prepare_checkpoint(name, out, env, ["observation.image", "observation.state"], False, reference)
        assert stds["observation.image"].shape == (3, 1, 1) and stds["observation.state"].shape == (4,)
