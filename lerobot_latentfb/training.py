"""In-memory training on a LeRobotDataset: the same policy, processors, optimizer preset and checkpoint
format as `lerobot-train`, without its per-frame data loader.

Why: on a 2-core machine `lerobot-train` spends ~40% of each step assembling batches frame by frame;
for the small state-only FetchPush data it is faster to normalise every frame once and sample index
batches. The benchmarks use this to fit their model grids in the time budget; the tests check that a
checkpoint written here loads exactly like a `lerobot-train` one.
"""

import json
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.feature_utils import dataset_to_policy_features
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.history import history_indices
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors


def normalised_frames(dataset: LeRobotDataset, preprocess, n_obs_steps: int = 1) -> dict[str, torch.Tensor]:
    """Every frame's state inputs and action, through the policy preprocessor (normalised); with
    `n_obs_steps` > 1 each observation is the (n_obs_steps, D) history ending at that frame."""
    keys = [k for k in dataset.meta.features if k.startswith("observation.") or k == "action"]
    columns = dataset.hf_dataset.with_format("torch")
    episode_index = np.asarray(dataset.hf_dataset["episode_index"])
    order = np.lexsort((np.asarray(dataset.hf_dataset["frame_index"]), episode_index))
    normalised = preprocess({k: torch.stack(list(columns[k])).float()[order] for k in keys})
    frames = {k: normalised[k] for k in keys}  # the pipeline also adds non-tensor bookkeeping entries
    if n_obs_steps > 1:
        window = torch.from_numpy(history_indices(episode_index[order], n_obs_steps))
        frames = {k: v[window] if k != "action" else v for k, v in frames.items()}
    return frames


def train_in_memory(
    config: LatentFBConfig,
    dataset: LeRobotDataset,
    steps: int,
    batch_size: int,
    seed: int,
    output_dir: Path,
    progress: bool = True,
) -> Path:
    """Train `config` on `dataset`; returns `output_dir/pretrained_model` (policy + processors)."""
    torch.manual_seed(seed)
    features = dataset_to_policy_features(dataset.meta.features)
    config.input_features = {k: f for k, f in features.items() if k.startswith("observation.")}
    config.output_features = {"action": features["action"]}
    policy = LatentFBPolicy(config)
    preprocess, postprocess = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    frames = normalised_frames(dataset, preprocess, config.n_obs_steps)
    n = len(frames["action"])
    optimizer_cfg = config.get_optimizer_preset()
    optimizer = optimizer_cfg.build(policy.get_optim_params())
    policy.train()
    log = []
    for step in tqdm(range(1, steps + 1), desc=f"train {config.head}", disable=not progress):
        idx = torch.randint(0, n, (batch_size,))
        loss, info = policy.forward({k: v[idx] for k, v in frames.items()})
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), optimizer_cfg.grad_clip_norm)
        optimizer.step()
        if step % max(1, steps // 10) == 0 or step == steps:
            log.append({"step": step, "loss": loss.item(), **info})
    out = output_dir / "pretrained_model"
    policy.save_pretrained(out)
    preprocess.save_pretrained(out)
    postprocess.save_pretrained(out)
    settings = {
        "steps": steps,
        "batch_size": batch_size,
        "seed": seed,
        "frames": n,
        "episodes": dataset.num_episodes,
    }
    (output_dir / "training_log.json").write_text(json.dumps({"settings": settings, "log": log}, indent=2))
    return out
