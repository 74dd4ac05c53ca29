"""Random-crop augmentation of the cameras and the local text encoder of task strings."""

import json

import pytest
import torch
import transformers  # the `text` extra, which `make install` installs
from conftest import small_config
from test_bad_input import raises
from test_images_language import TASKS, camera_batch, camera_config, write_task_dataset

from lerobot_latentfb.backbones import crop
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors
from lerobot_latentfb.training import train_in_memory

WORDS = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "open", "close", "the", "drawer", "wipe", "table"]


@pytest.fixture(scope="module")
def text_model(tmp_path_factory) -> str:
    """A tiny random BERT and its word-level tokenizer saved to a local folder, as a user saves MiniLM."""
    folder = tmp_path_factory.mktemp("text_model")
    transformers.BertTokenizerFast(vocab={w: i for i, w in enumerate(WORDS)}).save_pretrained(folder)
    torch.manual_seed(0)
    config = transformers.BertConfig(
        vocab_size=len(WORDS),
        hidden_size=16,
        num_hidden_layers=1,
        num_attention_heads=2,
        intermediate_size=32,
        max_position_embeddings=16,
    )
    transformers.BertModel(config).save_pretrained(folder)
    return str(folder)


def window_offsets(images: torch.Tensor, windows: torch.Tensor) -> list[tuple[int, int]]:
    """Every (top, left) where each window sits in its image, by brute force over all offsets."""
    (_, _, height, width), (h, w) = images.shape, windows.shape[-2:]
    found = []
    for image, window in zip(images, windows, strict=True):
        hits = [(t, left) for t in range(height - h + 1) for left in range(width - w + 1)
                if torch.equal(image[:, t : t + h, left : left + w], window)]  # fmt: skip
        assert len(hits) == 1
        found.append(hits[0])
    return found


def test_random_crop_takes_one_window_per_image_and_eval_takes_the_centre():
    torch.manual_seed(0)
    images = torch.rand(32, 3, 12, 10)
    offsets = window_offsets(images, crop(images, (8, 7), random=True))
    assert len(set(offsets)) > 4  # per image, not one window for the whole batch
    assert all(0 <= t <= 4 and 0 <= left <= 3 for t, left in offsets)
    assert set(window_offsets(images, crop(images, (8, 7), random=False))) == {(2, 1)}


def test_crop_moves_in_training_only():
    policy = LatentFBPolicy(camera_config(crop_shape=(12, 12)))
    batch = camera_batch(4)
    encoder = policy.model.images
    encoder.eval()
    assert torch.equal(encoder(batch), encoder(batch))  # the centre window: deterministic
    encoder.train()
    assert not torch.equal(encoder(batch), encoder(batch))
    assert policy.select_action(camera_batch(1)).shape == (1, 3)  # eval after training mode: centre again


def test_crop_larger_than_the_frame_is_an_error():
    with raises("policy.crop_shape.*within the camera frame \\(16, 16\\)"):
        LatentFBPolicy(camera_config(crop_shape=(20, 12)))
    with raises("policy.crop_shape.*\\(8, 8\\)"):  # checked against the frame after the resize step
        LatentFBPolicy(camera_config(resize_shape=(8, 8), crop_shape=(12, 12)))


def test_text_encoder_conditions_on_any_string_and_is_not_saved(text_model):
    torch.manual_seed(0)
    policy = LatentFBPolicy(camera_config(task_encoder="text", text_encoder_path=text_model))
    batch = {**camera_batch(tasks=TASKS), "action": torch.randn(6, 3)}
    loss, _ = policy.forward(batch)
    loss.backward()
    assert policy.model.text_projection.weight.grad.abs().sum() > 0
    assert not any("text.model" in k or "embeddings.word" in k for k in policy.state_dict())  # frozen, not saved
    embeddings = policy.model.text(["open the drawer", "close the drawer", "open the drawer"])
    assert not torch.allclose(embeddings[0], embeddings[1]) and torch.equal(embeddings[0], embeddings[2])
    assert torch.allclose(embeddings.norm(dim=-1), torch.ones(3))
    unseen = policy.select_action(camera_batch(1, tasks=["wipe the table"]))  # not in training: still encoded
    assert unseen.shape == (1, 3) and torch.isfinite(unseen).all()


def test_text_encoder_trains_through_the_dataset_and_reloads(tmp_path, text_model):
    dataset = write_task_dataset(tmp_path / "data")
    cfg = small_config("bc", state_dim=8, action_dim=7, task_encoder="text", text_encoder_path=text_model,
                       optimizer_lr=3e-3)  # fmt: skip
    out = train_in_memory(cfg, dataset, 300, 64, 0, tmp_path / "run", progress=False)
    assert json.loads((out / "config.json").read_text())["text_encoder_path"] == text_model
    policy = LatentFBPolicy.from_pretrained(out)
    pre, post = make_latentfb_pre_post_processors(policy.config, dataset.meta.stats)
    obs = {"observation.state": torch.zeros(8)}
    actions = [post(policy.select_action(pre({**obs, "task": t}))).mean().item() for t in TASKS]
    assert actions[0] > 0.5 and actions[1] < -0.5  # the sentence embedding decides the sign, as the table did


def test_text_encoder_errors_no_path_missing_folder_and_missing_task(tmp_path, text_model):
    with raises("policy.text_encoder_path.*task_encoder=text"):
        small_config(task_encoder="text")
    with raises("policy.text_encoder_path.*local folder"):
        LatentFBPolicy(small_config(task_encoder="text", text_encoder_path=str(tmp_path / "MiniLM")))
    policy = LatentFBPolicy(camera_config(task_encoder="text", text_encoder_path=text_model))
    with raises("task.*task_encoder=text"):
        policy.select_action(camera_batch(1))


def test_model_card_names_the_camera_settings_and_the_text_model_it_needs(text_model):
    from lerobot_latentfb.hub import model_card

    card = str(model_card(camera_config(task_encoder="text", text_encoder_path=text_model, crop_shape=(12, 12)),
                          "me/cam", "local/cam", "lerobot-train ..."))  # fmt: skip
    assert "| `vision_backbone` | `small_cnn` |" in card and "| `crop_shape` | `(12, 12)` |" in card
    assert "**not** in this repo" in card and "--policy.text_encoder_path" in card
    assert "vision_backbone" not in str(model_card(small_config(), "me/s", "local/s", "lerobot-train ..."))
