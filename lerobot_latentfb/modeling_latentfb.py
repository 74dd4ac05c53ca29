"""LatentFBPolicy: a thin LeRobot policy over the core `LatentFB` module (backbone + head)."""

import copy
import logging
import math
from collections import deque
from pathlib import Path
from typing import Unpack

import torch
from lerobot.policies.pretrained import ActionSelectKwargs, PreTrainedPolicy
from lerobot.utils.constants import ACTION
from safetensors import safe_open
from torch import Tensor, nn

from lerobot_latentfb.backbones import FrozenTextEncoder, ImageEncoder, StateBackbone
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.equations import ema_decay, ema_update
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.heads import BCHead, SkillHead, SkillInference
from lerobot_latentfb.model_card import model_card
from lerobot_latentfb.processor_latentfb import check_stats

# policy.switch_miss_warning: one reading every 50 training steps (a no-grad pass at μ(o): ~2% of a step), their
# running mean over ~10 readings, judged at each checkpoint saved from step 20000 on (the share has settled by then in
# every model of benchmarks/fetchpush/collapse; before, it falls from 22–33% in all of them).
SWITCH_CHECK_EVERY, SWITCH_MISS_DECAY, SWITCH_WARN_AFTER = 50, 0.9, 20000


class LatentFB(nn.Module):
    """Observation backbone + action head; the heads are in heads.py.

    o = state ⊕ each camera's pooled features (detached in the decoder's target; see `observation`); the
    trunk reads o ⊕ the task embedding. Without cameras and tasks, o is the state and nothing else runs.
    """

    def __init__(self, config: LatentFBConfig):
        super().__init__()
        self.config = config  # act() reads the execution settings (sample_latent, …) on each call
        self.images = None
        if config.image_keys:
            self.images = ImageEncoder(config.image_keys, config.vision_backbone, config.image_feature_dim,
                                       config.pretrained_backbone_weights, config.crop_shape,
                                       config.crop_is_random)  # fmt: skip
        table = config.task_encoder == "table"
        self.tasks = nn.Embedding(len(config.task_names), config.task_embedding_dim) if table else None
        self.task_index = {name: i for i, name in enumerate(config.task_names)}
        self.text, self.text_projection = None, None
        if config.task_encoder == "text":
            self.text = FrozenTextEncoder(config.text_encoder_path)
            self.text_projection = nn.Linear(self.text.dim, config.task_embedding_dim)
        self.has_context = bool(config.image_keys) or config.uses_task  # cameras or a task: `observation` runs
        trunk_dim = config.obs_dim + (config.task_embedding_dim if config.uses_task else 0)
        self.backbone = StateBackbone(config.state_keys, trunk_dim, config.hidden_dims, config.n_obs_steps)
        feature_dim = self.backbone.feature_dim
        skills = config.has_skills
        self.head = SkillHead(config, feature_dim, config.recon_dim) if skills else BCHead(config, feature_dim)

    def features(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The current observation vector o (B, D) and the backbone features h."""
        obs = self.pair_current(self.backbone.observation_vector(batch))
        if not self.has_context:
            return self.backbone.current_observation(obs), self.backbone(obs)
        obs, trunk_input = self.observation(obs, batch)
        return obs, self.backbone(trunk_input)

    def forward(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """The training loss on a checked batch: per-sample loss (B,) and per-sample terms (`SkillHead.loss`,
        `BCHead.loss`), with the head's ε `noise` when the caller draws it. Pure: no `.item()`, no data-dependent
        branch, so `torch.func` can vectorise it over a stack of models (`seed_batched`). `train_bf16`: a training
        step's GEMMs in bfloat16 (autocast), its loss and terms back in float32; evaluations (no grad) stay float32."""
        device = batch[ACTION].device.type
        with torch.autocast(device, torch.bfloat16, enabled=self.config.train_bf16 and torch.is_grad_enabled()):
            obs, h = self.features(batch)
            valid = (self.window_valid(batch),) if self.config.controller == "pi" else ()
            if not self.config.has_skills:
                per_sample, terms = self.head.loss(h, obs, batch[ACTION])
            else:
                per_sample, terms = self.head.loss(h, obs, batch[ACTION], *valid, noise=noise,
                                                   previous=self.previous_frame(batch))  # fmt: skip
        return per_sample.float(), {name: value.float() for name, value in terms.items()}

    def act(
        self,
        batch: dict[str, Tensor],
        obs: Tensor,
        previous_skill: Tensor | None = None,
        past: tuple[Tensor, Tensor] | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor | None, tuple[Tensor, Tensor] | None]:
        """Algorithm 1 on a checked batch: the action u (B, A), latent z (B, S), skill c (B,) and the PI integral's
        window (`SkillHead.act`); z and c are None for bc. `obs` is the observation vector (B, D), or the last
        n_obs_steps of them (B, T, D) for the history encoder; cameras and the task are read from `batch`.
        `previous_skill` is the last step's (hysteresis), `past` the PI integral's last W − 1 latents; a PI policy
        given a window of frames (B, W, D) (the held-out metrics) reads its past from those frames instead."""
        obs = self.pair_current(obs)
        if self.has_context:
            obs = self.observation(obs, batch)[1]
        cfg, h = self.config, self.backbone(obs)
        if cfg.controller == "pi" and h.ndim == 3:
            past = (self.head.latent(h[:, :-1], cfg.sample_latent), self.window_valid(batch)[:, :-1])
            h = h[:, -1]
        return self.head.act(h, cfg.sample_latent, cfg.skill_selection, cfg.sample_action, previous_skill,
                             cfg.skill_persistence, past)  # fmt: skip

    def pair_current(self, obs: Tensor) -> Tensor:
        """goal_descent_weight > 0 trains on (previous, current) frame pairs (B, 2, D): everything but its penalty
        reads the current frame alone, as a P-law policy does (`select_action` gets (B, D) as it is)."""
        return obs[:, -1] if self.config.goal_descent_weight and obs.ndim == 3 else obs

    def previous_frame(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor] | None:
        """The goal-descent penalty's preceding frame: its backbone features (B, F) and (B,) 1 where it is inside the
        episode; None when the penalty is off or the batch holds single frames (an evaluation's)."""
        obs = self.backbone.observation_vector(batch)
        if not self.config.goal_descent_weight or obs.ndim != 3:
            return None
        return self.backbone(obs[:, 0]), self.window_valid(batch)[:, 0]

    def window_valid(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, W) 1.0 for the window's frames inside the episode, from LeRobot's `<state key>_is_pad` (all 1 without
        it: a window that starts inside its episode)."""
        key = self.backbone.state_keys[0]
        pad = batch.get(f"{key}_is_pad")
        if pad is None:
            return batch[key].new_ones(batch[key].shape[:2])
        return (~pad.bool()).to(batch[key].dtype)

    def observation(self, state: Tensor, batch: dict) -> tuple[Tensor, Tensor]:
        """(o, trunk input) with cameras and / or a task.

        The decoder p(o|z) reconstructs the state (recon_cameras=False, the default: the config says why). With
        recon_cameras=True it also reconstructs the cameras' pooled features with the gradient stopped: z must then
        carry what the policy sees, while the image encoder is shaped by the action term alone — its features
        cannot shrink to make the reconstruction easy. The task is a condition, not reconstructed.
        """
        target, inputs = [state], [state]
        if self.images is not None:
            image_features = self.images(batch)
            if self.config.recon_cameras:
                target.append(image_features.detach())
            inputs.append(image_features)
        if self.tasks is not None:
            inputs.append(self.tasks(self.task_ids(batch, len(state))))
        if self.text is not None:
            embedding = self.text(task_strings(batch, len(state), "text"))
            inputs.append(self.text_projection(embedding.to(self.text_projection.weight.device)))
        return torch.cat(target, dim=-1), torch.cat(inputs, dim=-1)

    def task_ids(self, batch: dict, batch_size: int) -> Tensor:
        """Row of each frame's task string in the table; an unknown string names the known ones."""
        tasks = task_strings(batch, batch_size, "table")
        unknown = [t for t in tasks if t not in self.task_index]
        if unknown:
            raise LatentFBError(
                "task", f"task strings the policy was trained on ({len(self.task_index)}): {list(self.task_index)}",
                f"unknown {unknown[:3]}", "pass one of the known tasks, or train with --policy.task_encoder=text "
                "(a text model encodes any string)",
            )  # fmt: skip
        return torch.tensor([self.task_index[t] for t in tasks], device=self.tasks.weight.device)


def task_strings(batch: dict, batch_size: int, encoder: str) -> list[str]:
    """Each frame's task string: LeRobot batches carry them under `task` (a list, or one string for batch 1)."""
    tasks = batch.get("task")
    if tasks is None:
        raise LatentFBError(
            "task", f"each frame's task string in the batch (policy.task_encoder={encoder})",
            f"keys {sorted(k for k in batch if isinstance(k, str))}",
            "train on a LeRobotDataset whose frames have tasks; at eval pass batch['task'] (lerobot-eval does), "
            "or train with --policy.task_encoder=none",
        )  # fmt: skip
    tasks = [tasks] if isinstance(tasks, str) else list(tasks)
    if len(tasks) != batch_size:
        raise LatentFBError("task", f"{batch_size} task strings, one per frame", f"{len(tasks)} strings",
                            "pass one task string per row of the batch")  # fmt: skip
    return tasks


def resolve_tasks(config: LatentFBConfig, dataset_meta) -> None:
    """The task table's rows from the dataset's tasks (task_index order); a warning when a multi-task dataset
    trains a task-blind policy."""
    tasks = getattr(dataset_meta, "tasks", None)
    names = list(tasks.sort_values("task_index").index) if tasks is not None else []
    if config.task_encoder == "text":  # any string is encoded: no table to fill
        return
    if config.task_encoder == "none":
        if len(names) > 1:
            logging.warning(f"the dataset has {len(names)} tasks and the policy ignores them: pass "
                            "--policy.task_encoder=table to condition on the task string")  # fmt: skip
        return
    if not config.task_names:
        if not names:
            raise LatentFBError(
                "dataset.meta.tasks", "the task strings of a dataset (policy.task_encoder=table)",
                "no tasks" if dataset_meta is not None else "no dataset metadata",
                "record each frame's task (LeRobotDataset.add_frame(..., task=...)), pass --policy.task_names, "
                "or --policy.task_encoder=none",
            )  # fmt: skip
        config.task_names = names
    missing = [n for n in names if n not in config.task_names]
    if missing:
        raise LatentFBError("policy.task_names", "every task of the dataset", f"{missing[:3]} not in the table",
                            "train a new policy on this dataset, or add the tasks to --policy.task_names")  # fmt: skip


class LatentFBPolicy(PreTrainedPolicy):
    """Switching latent feedback controller policy (and its MDN / MDN+FB / BC baselines).

    Batches are LeRobot batches after the policy preprocessor: normalised `observation.state` /
    `observation.environment_state` (B, D) and, for training, `action` (B, A).
    """

    config_class = LatentFBConfig
    name = "latentfb"

    def __init__(self, config: LatentFBConfig, dataset_meta=None, dataset_stats=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        if dataset_stats is not None:
            # make_policy passes the stats lerobot-train's processors will normalise with, also when fine-tuning
            # (--policy.path), where LeRobot rebuilds the saved normaliser with them and never calls our processor
            # factory: a key they lack (e.g. renamed by a --rename_map) would pass through unnormalised.
            check_stats(config, dataset_stats)
        resolve_tasks(config, dataset_meta)  # LeRobot's make_policy passes the dataset's metadata here
        self.config = config
        self.model = LatentFB(config)
        # ema_decay > 0: the weights' moving average (`update`), the network execution reads (`acting`); the optimizer
        # never sees it. Its step count is a buffer, so a resumed run continues the warm-up where it stopped.
        self.ema = copy.deepcopy(self.model).requires_grad_(False) if config.ema_decay > 0 else None
        if self.ema is not None:
            self.register_buffer("ema_step", torch.zeros((), dtype=torch.long))
        # Read on every select_action: computed once here (the config properties rebuild their lists on each access).
        # (key, dimension) of every low-dim input, without and with the action (forward).
        inputs = tuple((key, config.input_features[key].shape[0]) for key in config.state_keys)
        self._expected = {False: inputs, True: (*inputs, (ACTION, config.action_dim))}
        self.image_keys, self._image_shape = config.image_keys, config.image_shape
        self.training_forwards = 0  # training-mode forward calls: the step a non-finite loss names
        self.switch_miss: float | None = None  # running mean of the switch miss share (`_read_switching`)
        self._warned = False  # switch_miss_warning warns once per process
        self.reset()

    def get_optim_params(self) -> list[dict]:
        """The trained weights (not the moving average's copy) in three groups: the switcher and the feedback law at
        their shares of η (`switcher_lr_scale`, `feedback_lr_scale`), the rest at η. An empty group is left out. At
        one η, one group: the optimizer state of a run saved before the groups existed still resumes."""
        lr = self.config.optimizer_lr
        if self.config.switcher_lr_scale == 1.0 and self.config.feedback_lr_scale == 1.0:
            return [{"params": list(self.model.parameters()), "lr": lr}]
        groups: dict[str, list[nn.Parameter]] = {"rest": [], "switcher": [], "feedback": []}
        for name, param in self.model.named_parameters():
            if name.startswith("head.switcher."):
                groups["switcher"].append(param)
            elif name in ("head.goals", "head.gains", "head.gains_integral"):
                groups["feedback"].append(param)
            else:
                groups["rest"].append(param)
        scales = {"rest": 1.0, "switcher": self.config.switcher_lr_scale, "feedback": self.config.feedback_lr_scale}
        return [{"params": params, "lr": lr * scales[group]} for group, params in groups.items() if params]

    @property
    def acting(self) -> LatentFB:
        """The network execution reads: the weights' moving average when ema_decay > 0, else the trained weights."""
        return self.model if self.ema is None else self.ema

    @torch.no_grad()
    def update(self) -> None:
        """After every optimizer step (LeRobot's train loop and `training.train_in_memory` call it): one step of the
        weights' moving average (`equations.ema_update`) when ema_decay > 0. Buffers (pruning's running skill masses)
        are copied, not averaged."""
        if self.ema is None:
            return
        self.ema_step += 1
        decay = ema_decay(int(self.ema_step), self.config.ema_decay)
        for average, value in zip(self.ema.parameters(), self.model.parameters(), strict=True):
            average.copy_(ema_update(average, value, decay))
        for average, value in zip(self.ema.buffers(), self.model.buffers(), strict=True):
            average.copy_(value)

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """LeRobot's push_model_to_hub asks for the card here: ours says what the model is (model_card.py)."""
        from lerobot_latentfb.provenance import command_line

        return model_card(self.config, self.config.repo_id, dataset_repo_id, command_line())

    def reset(self) -> None:
        """Called at every rollout start."""
        self.last_skill: Tensor | None = None  # (B,) skill executed by the last select_action
        self.last_latent: Tensor | None = None  # (B, S) latent z of the last select_action
        self.skill_switches: Tensor | None = None  # (B,) times the executed skill changed since reset
        # The last n_obs_steps observation vectors (history encoder only, else None), filled with the first one at
        # the start of a rollout, as LeRobot's policies do.
        n = self.config.n_obs_steps
        self._obs_queue: deque[Tensor] | None = deque(maxlen=n) if n > 1 else None
        # controller=pi: the integral's last W − 1 latents and their validity (B, W − 1, S), (B, W − 1); None at the
        # start of a rollout (the integral is reset at episode start)
        self._integral_past: tuple[Tensor, Tensor] | None = None

    # --- input checks -------------------------------------------------------------------------------
    def check_batch(self, batch: dict[str, Tensor], need_action: bool, history: bool = False) -> None:
        """Every expected key is there, batched (B, D) — or (B, T, D) for a training history — with the
        configured dimension."""
        if not isinstance(batch, dict):
            raise LatentFBError("batch", "a dict of feature name → tensor", type(batch).__name__,
                                "pass e.g. {'observation.state': tensor of shape (B, D)}")  # fmt: skip
        expected = self._expected[need_action]
        sizes: set[int] = set()  # the batch sizes B seen: more than one is an error, named key by key below
        for key, dim in expected:
            if key not in batch:
                raise LatentFBError(
                    key,
                    "this key in the batch",
                    f"keys {sorted(k for k in batch if isinstance(k, str))}",
                    "feed the policy the features it was trained with (see config.input_features)",
                )
            value = batch[key]
            steps = self.config.window_steps if history and key != ACTION else None
            shape_ok = isinstance(value, Tensor) and value.ndim >= 2 and value.shape[-1] == dim
            shape_ok = shape_ok and (value.shape[1:-1] == (steps,) if steps else value.ndim == 2)
            shape_ok = shape_ok and value.shape[0] >= 1
            if not shape_ok:
                found = f"shape {tuple(value.shape)}" if isinstance(value, Tensor) else type(value).__name__
                raise LatentFBError(
                    key,
                    f"a tensor of shape (B, {steps}, {dim})" if steps else f"a tensor of shape (B, {dim})",
                    found,
                    "pass batched (B ≥ 1), flattened features of the dimension the policy was built for",
                )
            if value.dtype != torch.float32:  # LeRobot's processors give float32; a cast here would hide a bug
                raise LatentFBError(key, "dtype torch.float32", str(value.dtype), "convert with tensor.float()")
            sizes.add(value.shape[0])
        for key in self.image_keys:
            self._check_image(batch, key)
            sizes.add(batch[key].shape[0])
        if len(sizes) > 1:
            found = {key: batch[key].shape[0] for key in [*(k for k, _ in expected), *self.image_keys]}
            raise LatentFBError("batch", "one batch size B for every feature", f"sizes {found}",
                                "stack the same frames for every key")  # fmt: skip

    def _check_image(self, batch: dict[str, Tensor], key: str) -> None:
        """A camera the policy was trained with: (B, 3, H, W) float32 in the trained size, channels first."""
        if key not in batch:
            raise LatentFBError(key, "this camera, which the policy was trained with",
                                f"keys {sorted(k for k in batch if isinstance(k, str))}",
                                "feed every camera in config.image_keys (check the env's camera names)")  # fmt: skip
        value, shape = batch[key], self._image_shape
        if not isinstance(value, Tensor) or value.ndim != 4 or tuple(value.shape[1:]) != shape:
            found = f"shape {tuple(value.shape)}" if isinstance(value, Tensor) else type(value).__name__
            channels_last = isinstance(value, Tensor) and value.ndim == 4 and value.shape[-1] == 3
            raise LatentFBError(
                key, f"a float image batch of shape (B, {', '.join(map(str, shape))})", found,
                "channels come first: permute (B, H, W, C) → (B, C, H, W)" if channels_last else
                f"resize to {shape[1:]} (the policy preprocessor does this when policy.resize_shape is set)",
            )  # fmt: skip
        if value.dtype != torch.float32:
            raise LatentFBError(key, "dtype torch.float32 in [0, 1]", str(value.dtype),
                                "convert with tensor.float() / 255 (LeRobot's env preprocessing does)")  # fmt: skip

    def _check_finite(self, batch: dict[str, Tensor], obs: Tensor) -> None:
        """One check on the concatenated observation (the hot path); the key is found only on failure."""
        total = obs.sum()
        for key in self.image_keys:
            total = total + batch[key].sum()
        if math.isfinite(total.item()):  # one reduction; any NaN/inf makes the sum non-finite
            return
        for key in [*self.config.state_keys, *self.image_keys]:
            bad = (~torch.isfinite(batch[key])).sum().item()
            if bad:
                raise LatentFBError(
                    key, "finite values", f"{bad} NaN/inf entries",
                    "check the sensor / env observation before calling select_action",
                )  # fmt: skip

    # --- training -----------------------------------------------------------------------------------
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Loss = −ELBO (latentfb), −log p(u|z) (mdn_fb, mdn) or MSE (bc); per-term means in the dict."""
        self.check_batch(batch, need_action=True, history=self.config.window_steps > 1)
        if self.training:
            self.training_forwards += 1
        per_sample, terms = self.model(batch)
        info = {name: value.mean().item() for name, value in terms.items()}
        reads = self.config.has_skills and self.config.switch_miss_warning
        if self.training and reads and self.training_forwards % SWITCH_CHECK_EVERY == 0:
            self._read_switching(batch)
        if self.training and self.switch_miss is not None:  # every step: LeRobot's log line shows each step's info
            info["switch_miss"] = self.switch_miss
        loss = per_sample.mean()
        if not math.isfinite(loss.item()):  # raised before backward and the optimizer step: weights stay finite
            self.non_finite_loss(batch, terms, per_sample)
        if reduction == "none":
            return per_sample, info
        return loss, info

    @torch.no_grad()
    def _read_switching(self, batch: dict[str, Tensor]) -> None:
        """The batch's share where p(δ|μ(o)) and q(δ|μ(o),u) pick different skills, into its running mean."""
        valid = (self.model.window_valid(batch),) if self.config.controller == "pi" else ()
        inference = self.model.head.infer(self.model.features(batch)[1], batch[ACTION], False, *valid)
        miss = (inference.skill_prior.argmax(-1) != inference.skill_posterior.argmax(-1)).float().mean().item()
        previous = self.switch_miss
        self.switch_miss = miss if previous is None else SWITCH_MISS_DECAY * previous + (1 - SWITCH_MISS_DECAY) * miss

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """LeRobot's checkpoint writer (lerobot-train calls it every --save_freq steps and at the end), after the
        switch-miss check: the share falls for every model early in training and settles by ~20000 steps
        (`benchmarks/fetchpush/collapse`), so a checkpoint is judged only from `SWITCH_WARN_AFTER` steps on."""
        threshold = self.config.switch_miss_warning
        settled = self.switch_miss is not None and self.training_forwards >= SWITCH_WARN_AFTER
        if threshold and settled and self.switch_miss > threshold and not self._warned:
            self._warned = True
            logging.warning(
                f"policy.switch_miss_warning: at step {self.training_forwards} the switcher p(δ|z) and the skill "
                f"posterior q(δ|z,u) disagree on {100 * self.switch_miss:.1f}% of the training frames (running mean), "
                f"above {100 * threshold:.0f}%. On FetchPush the models above it were the ones that collapsed in "
                "closed loop (benchmarks/fetchpush/collapse); on another task the share that matters may differ. "
                "Save checkpoints (--save_freq) and select one in closed loop (latentfb-select), or train another "
                "seed; --policy.switch_miss_warning=0 turns this off"
            )  # fmt: skip
        super()._save_pretrained(save_directory, state_dict)

    def non_finite_loss(self, batch: dict[str, Tensor], terms: dict[str, Tensor], per_sample: Tensor):
        """Name what went non-finite: an input key, else the loss terms, the step and the batch rows."""
        for key in [*self.config.state_keys, *self.image_keys, ACTION]:
            bad = (~torch.isfinite(batch[key])).sum().item()
            if bad:
                raise LatentFBError(key, "finite values in the training batch", f"{bad} NaN/inf entries",
                                    "clean the dataset (LeRobotDataset frames) before training")  # fmt: skip
        bad_terms = [name for name, value in terms.items() if not torch.isfinite(value).all()]
        rows = torch.nonzero(~torch.isfinite(per_sample)).flatten()
        frames = batch["index"][rows].flatten().tolist() if "index" in batch else rows.tolist()
        raise LatentFBError(
            "loss", "a finite loss",
            f"non-finite term(s) {bad_terms} at training step {self.training_forwards} (forward calls of this "
            f"process), batch {'frame indices' if 'index' in batch else 'rows'} {frames[:10]}",
            "lower --policy.optimizer_lr or raise --policy.std_floor / --policy.action_std_floor; nothing was saved "
            "after this step",
        )  # fmt: skip

    # --- execution ----------------------------------------------------------------------------------
    def select_action(self, batch: dict[str, Tensor], **kwargs: Unpack[ActionSelectKwargs]) -> Tensor:
        """Algorithm 1 for a batch of observations: (B, A). Sets `last_skill`, `last_latent` and `skill_switches`.

        `kwargs`: PreTrainedPolicy's signature (`noise`, for diffusion / flow policies); Algorithm 1 has no use for it.
        """
        if torch.is_grad_enabled():  # no_grad only when needed: entering it costs ~10 µs a step, and rollouts
            with torch.no_grad():  # (lerobot-eval: inference_mode) already run with grad off
                return self.select_action(batch)
        if self.training:  # checked, not forced: Module.eval() walks every submodule on each call
            self.eval()
        self.check_batch(batch, need_action=False)
        obs = self.acting.backbone.observation_vector(batch)
        if not torch.compiler.is_compiling():  # its .item() would break a torch.compile graph: eager calls only
            self._check_finite(batch, obs)
        if self._obs_queue is not None:
            obs = self._history(obs)
        previous = self.last_skill
        if previous is not None and len(previous) != len(obs):  # another batch of envs: its own episodes
            previous, self._integral_past = None, None
        action, z, skill, window = self.acting.act(batch, obs, previous, self._integral_past)
        if skill is None:  # bc: no skills to record
            return action
        if window is not None:  # the PI integral's next past: this window without its oldest step (__dict__: below)
            self.__dict__["_integral_past"] = (window[0][:, 1:], window[1][:, 1:])
        switches = self.skill_switches + (skill != previous) if previous is not None else torch.zeros_like(skill)
        # Written into __dict__: Module.__setattr__ checks parameters, buffers and submodules on every write, a
        # per-step cost the control loop would pay three times; item writes (not __dict__.update) are what
        # torch.compile traces without a graph break.
        state = self.__dict__
        state["last_latent"], state["last_skill"], state["skill_switches"] = z, skill, switches
        return action

    def _history(self, obs: Tensor) -> Tensor:
        """(B, T, D): the last n_obs_steps observation vectors; a rollout's first one fills the queue."""
        while len(self._obs_queue) < self._obs_queue.maxlen - 1:
            self._obs_queue.append(obs)
        self._obs_queue.append(obs)
        return torch.stack(list(self._obs_queue), dim=1)

    def goals_and_gains(self) -> tuple[Tensor, Tensor]:
        """Each skill's latent goal g_c (C, S) and gain K_c (C, A, S); for `mdn` read off its linear means (eq. 2)."""
        if not self.config.has_skills:
            raise LatentFBError("policy.head", "a head with skills (latentfb, mdn_fb, mdn)", repr(self.config.head),
                                "bc has no goals or gains; train a skill head")  # fmt: skip
        return self.acting.head.goals_and_gains()

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Unpack[ActionSelectKwargs]) -> Tensor:
        """(B, n_action_steps = 1, A): one action per step, as in the paper (kwargs: as select_action)."""
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def infer_skills(self, batch: dict[str, Tensor], use_actions: bool = True) -> SkillInference:
        """Latent z, skill prior p(δ|z), posterior q(δ|z,u) (when `use_actions` and the batch has
        `action`) and the chosen skill, for a preprocessed batch of observations. Not for `bc`."""
        if not self.config.has_skills:
            raise LatentFBError(
                "policy.head",
                "a head with skills (latentfb, mdn_fb, mdn)",
                repr(self.config.head),
                "train a skill head to inspect skills",
            )
        # LeRobot's preprocessor output carries `action: None` for an observation-only batch: no action, as absent
        use_actions = use_actions and isinstance(batch, dict) and batch.get(ACTION) is not None
        self.check_batch(batch, need_action=use_actions, history=self.config.window_steps > 1)
        obs, h = self.acting.features(batch)
        self._check_finite(batch, obs)
        action = batch[ACTION] if use_actions else None
        if action is not None and not torch.isfinite(action).all():
            raise LatentFBError(ACTION, "finite values", f"{(~torch.isfinite(action)).sum().item()} NaN/inf entries",
                                "clean the actions, or pass use_actions=False")  # fmt: skip
        valid = (self.acting.window_valid(batch),) if self.config.controller == "pi" else ()
        return self.acting.head.infer(h, action, self.config.sample_latent, *valid)

    # --- checkpoints --------------------------------------------------------------------------------
    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot loads with strict=False and only logs mismatches; a mismatch here is an error."""
        expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
        try:
            with safe_open(model_file, framework="pt") as f:
                found = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118
        except Exception as err:  # safetensors raises its own error types for truncated / corrupted files
            raise LatentFBError(model_file, "a readable safetensors file", f"{type(err).__name__}: {err}",
                                "the file is corrupted or truncated: copy it again, or retrain") from None  # fmt: skip
        if found != expected:
            missing = sorted(set(expected) - set(found))
            unexpected = sorted(set(found) - set(expected))
            mismatched = [k for k in expected if k in found and found[k] != expected[k]]
            shapes = [f"{k}: {found[k]} vs {expected[k]}" for k in mismatched]
            fix = ("load the checkpoint with its own config.json (do not override head, n_skills, latent_dim or "
                   "hidden_dims), or retrain")  # fmt: skip
            decoder = any(".decoder" in k for k in mismatched)
            if decoder and model.config.image_features and not model.config.recon_cameras:
                # the decoder's width is recon_dim: weights that reconstruct the camera features too (the default
                # before recon_cameras defaulted to false), and a config.json without the field reads as false
                fix = 'the weights reconstruct the camera features: add "recon_cameras": true to its config.json'
            raise LatentFBError(
                model_file,
                "parameters matching the policy config",
                f"missing {missing[:5]}, unexpected {unexpected[:5]}, shape mismatches {shapes[:5]}",
                fix,
            )
        return super()._load_as_safetensor(model, model_file, map_location, strict=True)
