"""In-memory training on a LeRobotDataset: the same policy, processors, optimizer preset and checkpoint
format as `lerobot-train`, without its per-frame data loader.

Why: on a 2-core machine `lerobot-train` spends ~40% of each step assembling batches frame by frame;
for the small state-only FetchPush data it is faster to normalise every frame once and sample index
batches. The benchmarks use this to fit their model grids in the time budget; the tests check that a
checkpoint written here loads exactly like a `lerobot-train` one.

Any LeRobot policy type trains here too (ACT, Diffusion: the peers benchmark), built by LeRobot's own factories
(`make_policy`, `make_pre_post_processors`, the config's optimizer and scheduler presets), its frames read once
through the dataset with the config's delta timestamps (observation history, action chunks and their `_is_pad`
masks, as lerobot-train's data loader gives them). Its held-out action error is that of the first action of
`predict_action_chunk` against the frame's own action, on at most `HELD_OUT_ACTION_FRAMES` evenly spaced frames.
"""

import copy
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.feature_utils import dataset_to_policy_features
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.frames import frame_columns, frame_order, numpy_columns, windowed
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors


def normalised_frames(dataset: LeRobotDataset, preprocess, n_obs_steps: int = 1) -> dict[str, torch.Tensor]:
    """Every frame's state inputs and action, through the policy preprocessor (normalised); with
    `n_obs_steps` > 1 (the config's `window_steps`) each observation is the (n_obs_steps, D) window ending at that
    frame, with its `<key>_is_pad` mask."""
    keys = [k for k in dataset.meta.features if k.startswith("observation.") or k == "action"]
    order, episode_index = frame_order(dataset)
    normalised = preprocess(frame_columns(dataset, keys))
    frames = {k: normalised[k] for k in keys}  # the pipeline also adds non-tensor bookkeeping entries
    if dataset.meta.tasks is not None:  # each frame's task string, for task conditioning (unused otherwise)
        names = dataset.meta.tasks.sort_values("task_index").index.to_numpy()
        frames["task"] = names[numpy_columns(dataset, ["task_index"])["task_index"][order]]
    if n_obs_steps > 1:
        frames = windowed(frames, episode_index[order], n_obs_steps, lambda v, i: v[torch.from_numpy(i)])
        frames = {k: torch.from_numpy(v) if k.endswith("_is_pad") else v for k, v in frames.items()}
    return frames


HELD_OUT_ACTION_FRAMES = 1024  # a LeRobot policy's held-out action error reads this many frames at most (Diffusion
# denoises every one of them at every evaluation)


def windowed_frames(dataset: LeRobotDataset, config: PreTrainedConfig, preprocess) -> dict[str, torch.Tensor]:
    """Every frame of `dataset` as lerobot-train's loader gives it to `config`'s policy (the delta timestamps'
    observation windows, action chunks and `_is_pad` masks), normalised by its preprocessor."""
    delta = resolve_delta_timestamps(config, dataset.meta)
    source = LeRobotDataset(dataset.repo_id, root=dataset.root, episodes=dataset.episodes, delta_timestamps=delta)
    keys = [k for k in source[0] if k.startswith("observation.") or k == "action" or k.endswith("_is_pad")]
    items = [source[i] for i in range(len(source))]
    normalised = preprocess({k: torch.stack([item[k] for item in items]) for k in keys})
    return {k: normalised[k] for k in keys}


@torch.no_grad()
def lerobot_held_out_metrics(policy: PreTrainedPolicy, frames: dict[str, torch.Tensor]) -> dict[str, float]:
    """A LeRobot policy's held-out loss and the error of the first action of `predict_action_chunk` (the one
    `select_action` executes) against each frame's own action, on a fixed subset; fixed RNG, training RNG untouched."""
    current = -min(policy.config.action_delta_indices or [0])  # the frame's own action in its action window
    n = len(frames["action"])
    subset = torch.linspace(0, n - 1, min(n, HELD_OUT_ACTION_FRAMES)).long()
    with torch.random.fork_rng():
        torch.manual_seed(0)
        loss = policy.forward(frames)[0].item()
        policy.reset()
        observed = {k: v[subset] for k, v in frames.items() if k.startswith("observation.") and "_is_pad" not in k}
        first = policy.predict_action_chunk(observed)[:, 0]
    policy.train()  # ACT's predict_action_chunk switches to eval mode
    target = frames["action"][subset]
    target = target[:, current] if target.dim() == 3 else target
    return {"val_loss": loss, "val_action_mse": ((first - target) ** 2).mean().item()}


def lerobot_setup(config: PreTrainedConfig, dataset: LeRobotDataset, val_dataset: LeRobotDataset | None) -> tuple:
    """A LeRobot policy type's model, processors, frames, held-out frames and held-out metrics."""
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocess, postprocess = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    frames = windowed_frames(dataset, config, preprocess)
    val = windowed_frames(val_dataset, config, preprocess) if val_dataset is not None else None
    return policy, preprocess, postprocess, frames, val, lerobot_held_out_metrics


def latentfb_setup(config: LatentFBConfig, dataset: LeRobotDataset, val_dataset: LeRobotDataset | None) -> tuple:
    """The latentfb policy's model, processors, frames, held-out frames and held-out metrics."""
    policy = LatentFBPolicy(config, dataset_meta=dataset.meta)  # as lerobot-train builds it (task table)
    preprocess, postprocess = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    frames = normalised_frames(dataset, preprocess, config.window_steps)
    val = normalised_frames(val_dataset, preprocess, config.window_steps) if val_dataset is not None else None
    return policy, preprocess, postprocess, frames, val, held_out_metrics


@dataclass(frozen=True)
class Plateau:
    """Train until held-out demos stop improving (instead of a fixed budget that favours fast learners).

    Every `eval_every` steps the held-out objective (the head's own loss) and the held-out executed-action
    error (Algorithm 1's action vs the demo action, MSE in normalised units) are measured. Training stops
    once NEITHER has improved by more than `rel_tol` of its best for `patience` evaluations, or at
    `max_steps`. The weights with the best held-out action error are
    kept: model selection on held-out demos, never on evaluation episodes (`train_in_memory`'s
    `keep_from_min_steps`: only those from `min_steps` on).
    """

    eval_every: int = 1000  # steps between held-out evaluations
    patience: int = 4  # evaluations without improvement before stopping
    min_steps: int = 5000  # never stop before this
    max_steps: int = 40000  # hard cap (reported: a run that hits it had not plateaued)
    rel_tol: float = 0.01  # an improvement must exceed this fraction of the best value (max(|best|, 1) for the loss)


@torch.no_grad()
def held_out_metrics(policy: LatentFBPolicy, frames: dict[str, torch.Tensor]) -> dict[str, float]:
    """Held-out loss and executed-action MSE; a fixed RNG for the loss's z-samples, training RNG untouched."""
    with torch.random.fork_rng():
        torch.manual_seed(0)
        loss = policy.forward(frames)[0].item()
        # The network execution reads (the weights' moving average with ema_decay > 0): works for history windows too
        obs = policy.acting.backbone.observation_vector(frames)
        action = policy.acting.act(frames, obs)[0]  # Algorithm 1 (no previous skill: persistence needs a rollout)
    return {"val_loss": loss, "val_action_mse": ((action - frames["action"]) ** 2).mean().item()}


def save(policy: PreTrainedPolicy, preprocess, postprocess, out: Path) -> Path:
    """A loadable checkpoint folder: the policy and its processors, as lerobot-train's pretrained_model."""
    policy.save_pretrained(out)
    preprocess.save_pretrained(out)
    postprocess.save_pretrained(out)
    return out


@dataclass
class PlateauWatch:
    """One run's learning curve and `Plateau` bookkeeping: `train_in_memory` keeps one, `seed_batched` one per member.

    `keep_from_min_steps`: only evaluations at step ≥ min_steps may be kept (see `train_in_memory`)."""

    plateau: Plateau | None
    keep_from_min_steps: bool = False
    log: list[dict] = field(default_factory=list)
    best: dict[str, float] = field(default_factory=lambda: {"val_loss": math.inf, "val_action_mse": math.inf})
    since: int = 0  # evaluations without improvement
    stopped: int | None = None  # the plateau's step; None: fixed budget, or not (yet) reached
    best_state: dict[str, torch.Tensor] | None = None  # the kept weights
    best_step: int = 0
    kept_mse: float = math.inf

    def record(self, row: dict, state: Callable[[], dict[str, torch.Tensor]]) -> bool:
        """Log one evaluation's `row`; keep `state()` when its held-out action error is the best so far; True once the
        plateau is reached (neither held-out value improved by rel_tol for `patience` evaluations, from min_steps)."""
        self.log.append(row)
        plateau = self.plateau
        if plateau is None:
            return False
        improved_loss = row["val_loss"] < self.best["val_loss"] - plateau.rel_tol * max(abs(self.best["val_loss"]), 1)
        improved_action = row["val_action_mse"] < self.best["val_action_mse"] * (1 - plateau.rel_tol)
        self.best["val_loss"] = min(self.best["val_loss"], row["val_loss"])
        self.best["val_action_mse"] = min(self.best["val_action_mse"], row["val_action_mse"])
        candidate = row["step"] >= plateau.min_steps or not self.keep_from_min_steps
        if candidate and row["val_action_mse"] < self.kept_mse:
            self.kept_mse, self.best_state, self.best_step = row["val_action_mse"], copy.deepcopy(state()), row["step"]
        self.since = 0 if improved_loss or improved_action else self.since + 1
        if self.since >= plateau.patience and row["step"] >= plateau.min_steps:
            self.stopped = row["step"]
        return self.stopped is not None

    def finish(self, policy: PreTrainedPolicy, preprocess, postprocess, output_dir: Path, settings: dict) -> Path:
        """Load the kept weights into `policy`, save it as `output_dir/pretrained_model` and write the learning curve
        and `settings` (with the steps run, the plateau's and the kept step) to `output_dir/training_log.json`."""
        if self.best_state is not None:
            policy.load_state_dict(self.best_state)
        out = save(policy, preprocess, postprocess, output_dir / "pretrained_model")
        settings = {
            "steps": self.log[-1]["step"],
            **settings,
            "plateau": asdict(self.plateau) if self.plateau else None,
            "plateau_step": self.stopped,  # None: fixed budget, or the cap was hit before a plateau
            "kept_step": self.best_step if self.best_state is not None else self.log[-1]["step"],
        }
        (output_dir / "training_log.json").write_text(json.dumps({"settings": settings, "log": self.log}, indent=2))
        return out


def train_in_memory(
    config: PreTrainedConfig,
    dataset: LeRobotDataset,
    steps: int,
    batch_size: int,
    seed: int,
    output_dir: Path,
    progress: bool = True,
    val_dataset: LeRobotDataset | None = None,
    plateau: Plateau | None = None,
    on_step: Callable[[int, LatentFBPolicy, dict[str, torch.Tensor]], None] | None = None,
    keep_from_min_steps: bool = False,
    snapshot_every: int = 0,
) -> Path:
    """Train `config` (latentfb, or any LeRobot policy type) on `dataset`; returns `output_dir/pretrained_model`
    (policy + processors).

    Fixed budget: `steps`. With `val_dataset` and `plateau`: until the held-out plateau (see `Plateau`;
    `steps` is then ignored), normalised with the TRAINING stats; the learning curve goes to
    training_log.json. `on_step(step, policy, batch)` runs after every optimizer step (the soak's monitor).
    `keep_from_min_steps`: only the plateau's evaluations at step ≥ min_steps may be kept, so its floor binds the kept
    model too, not only the stop (False: the best evaluation of the whole run). `snapshot_every` > 0: the weights every
    that many steps are also saved, each a loadable checkpoint `output_dir/snapshots/step_<n>` (closed-loop selection
    and learning curves read them); saving draws no random numbers, so training is the same with and without.
    """
    torch.manual_seed(seed)
    started = time.perf_counter()
    set_features(config, dataset)
    setup = latentfb_setup if isinstance(config, LatentFBConfig) else lerobot_setup
    policy, preprocess, postprocess, frames, val, metrics = setup(config, dataset, val_dataset)
    check_plateau(plateau, val)
    max_steps = plateau.max_steps if plateau else steps
    every = plateau.eval_every if plateau else max(1, steps // 10)
    n = len(frames["action"])
    optimizer_cfg = config.get_optimizer_preset()
    optimizer = optimizer_cfg.build(policy.get_optim_params())
    scheduler_cfg = config.get_scheduler_preset()  # Diffusion's warm-up and cosine decay (latentfb, ACT: none)
    scheduler = scheduler_cfg.build(optimizer, max_steps) if scheduler_cfg is not None else None
    policy.train()
    watch = PlateauWatch(plateau, keep_from_min_steps)
    name = getattr(config, "head", config.type)
    for step in tqdm(range(1, max_steps + 1), desc=f"train {name}", disable=not progress):
        idx = torch.randint(0, n, (batch_size,))
        batch = {k: v[idx.numpy()] if k == "task" else v[idx] for k, v in frames.items()}
        loss, info = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), optimizer_cfg.grad_clip_norm)  # unclipped
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        if callable(getattr(policy, "update", None)):  # as lerobot-train: latentfb's moving average of the weights
            policy.update()
        if on_step is not None:
            on_step(step, policy, batch)
        if snapshot_every and step % snapshot_every == 0:
            save(policy, preprocess, postprocess, output_dir / "snapshots" / f"step_{step}")
        if step % every and step != max_steps:
            continue
        info = {k: v for k, v in (info or {}).items() if isinstance(v, int | float)}  # Diffusion's is None
        row = {"step": step, "loss": loss.item(), "grad_norm": grad_norm.item(), **info,
               **(metrics(policy, val) if val else {})}  # fmt: skip
        if watch.record(row, policy.state_dict):
            break
    settings = {"batch_size": batch_size, "seed": seed, "frames": n, "episodes": dataset.num_episodes}
    settings["wall_seconds"] = time.perf_counter() - started  # setup and training, on this machine and its load
    return watch.finish(policy, preprocess, postprocess, output_dir, settings)


def set_features(config: PreTrainedConfig, dataset: LeRobotDataset) -> None:
    """The policy's input and output features from the dataset's, as lerobot-train sets them."""
    features = dataset_to_policy_features(dataset.meta.features)
    config.input_features = {k: f for k, f in features.items() if k.startswith("observation.")}
    config.output_features = {"action": features["action"]}


def check_plateau(plateau: Plateau | None, val: dict | None) -> None:
    if plateau is not None and val is None:
        raise LatentFBError("val_dataset", "held-out demos to detect the plateau", "None", "pass val_dataset")
