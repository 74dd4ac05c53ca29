"""Configuration of the latentfb policy and its baselines (one flag: `--policy.head`)."""

import math
from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig
from lerobot.optim.schedulers import (
    ConstantWithWarmupSchedulerConfig,
    CosineDecayWithWarmupSchedulerConfig,
    LRSchedulerConfig,
)
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_latentfb.errors import LatentFBError

HEADS = ("latentfb", "mdn_fb", "mdn", "bc")
# The checkpoint format this code writes and reads: bumped whenever the parameter layout or the meaning of a saved
# field changes (tests/fixtures/checkpoints/v<N> holds one checkpoint per head of every version still readable).
FORMAT_VERSION = 1
SKILL_SELECTIONS = ("argmax", "sample")
CONTROLLERS = ("p", "pi")  # eq. 2's P law | the follow-up's latent PI controller
GOAL_INITS = ("random", "kmeans")  # G ~ N(0, I) | k-means centres of the first training batch's μ(o)
INTEGRAL_SWITCHES = ("keep", "reset")  # at a skill switch: keep the integral's window, or clear it
TASK_ENCODERS = ("none", "table", "text")
VISION_BACKBONES = ("resnet18", "resnet34", "small_cnn")  # backbones.ImageEncoder

# Each head's shipped defaults for the fields left None below, from the FetchPush study's TUNING seeds, trained on
# DART demos at batch 256 (benchmarks/fetchpush/study/STUDY.md, "Tuning"; the eval seeds made no decision). Every
# head had the same budget: 3 training configurations, then 3 executions, one tuning seed. Chosen under an earlier
# rule that asked a gain to exceed what the run detects; docs/statistics.md says why it is gone. `--preset=baselines`
# re-derives the baselines' values on 3 tuning seeds (each at its best point estimate); until it is complete, these
# stay.
HEAD_DEFAULTS = {
    # ELBO weights recon 0.1, KL(z) 0.1 over the paper's 1, 1 (−68 points: the 28-d reconstruction term swamps the
    # 3-d action term); lr 1e-3 (3e-4: −30); z ~ q(z|o), as Algorithm 1 prints it (the mean z: −4.0, a tie).
    "latentfb": {"optimizer_lr": 1e-3, "hidden_dims": (256, 256), "recon_weight": 0.1, "kl_z_weight": 0.1,
                 "sample_latent": True, "sample_action": False, "skill_persistence": 0.0},
    # The earlier rule reset both earlier picks: lr 3e-4 won by +7.7 where 8.4 was detectable, persistence 1 nat by +1.0
    # where 5.3 was (and lost on the eval seeds, STUDY.md (d)): lr 1e-3 and Algorithm 1's argmax skill.
    "mdn_fb": {"optimizer_lr": 1e-3, "hidden_dims": (256, 256), "recon_weight": 1.0, "kl_z_weight": 1.0,
               "sample_latent": False, "sample_action": False, "skill_persistence": 0.0},
    # The earlier rule reset both picks too: lr 3e-4 won by +7.0 where 7.6 was detectable, the sampled action by +1.0
    # where 6.1 was: lr 1e-3 and Algorithm 1's mean action. Results made before (the quick benchmark, the committed
    # demo models, LASA, MT10, segmentation, peers) ran MDN at lr 3e-4 with the sampled action; `make demo` says so.
    "mdn": {"optimizer_lr": 1e-3, "hidden_dims": (256, 256), "recon_weight": 1.0, "kl_z_weight": 1.0,
            "sample_latent": False, "sample_action": False, "skill_persistence": 0.0},
    # The earlier rule reset 512×512 (+16.7 where 17.4 was detectable) to 256×256; lr 1e-3.
    "bc": {"optimizer_lr": 1e-3, "hidden_dims": (256, 256), "recon_weight": 1.0, "kl_z_weight": 1.0,
           "sample_latent": False, "sample_action": False, "skill_persistence": 0.0},
}  # fmt: skip
# Named presets over HEAD_DEFAULTS (issue 21 §3). robust = HEAD_DEFAULTS as chosen on FetchPush above; paper =
# latentfb on eq. 14's own ELBO weights (recon 1, KL(z) 1), for reproducing the paper. The segmentation benchmark
# measured paper as the candidate "interpretable" preset (benchmarks/segmentation): its posterior ARI was no
# better than robust's and its closed-loop ARI lower, though it hit the true skill count more often; FetchPush's
# tuning had it at −68 points. No preset serves interpretability better than robust, so none is named for it.
PRESET_OVERRIDES = {"robust": {}, "paper": {"latentfb": {"recon_weight": 1.0, "kl_z_weight": 1.0}}}
EXECUTION_KEYS = ("sample_latent", "sample_action", "skill_persistence", "integral_switch")  # not training
# Fields added to the config after checkpoints were saved without them: the value each such checkpoint was trained
# with. `jobs.same_config` reads a missing field as this value, so adding a field whose default reproduces the old
# behaviour keeps every cached model, while recon_cameras (added with a new default, False) does not.
PRE_FIELD_VALUES = {"recon_cameras": True, "optimizer_grad_clip_norm": 10.0, "switcher_lr_scale": 1.0,
                    "feedback_lr_scale": 1.0, "switcher_hidden_dims": [], "switcher_balance": 0.0,
                    "train_bf16": False, "goal_descent_weight": 0.0}  # fmt: skip
# Fields that change what a training run logs or says, never its weights: a cached model is reused whatever they were.
NOT_TRAINING_FIELDS = ("switch_miss_warning",)


@PreTrainedConfig.register_subclass("latentfb")
@dataclass
class LatentFBConfig(PreTrainedConfig):
    """Switching latent feedback controller (paper §III-B) and its baselines on one backbone.

    Heads (`head`):
      - `latentfb`: the full model (MDN+FB+SW): stochastic encoder q(z|o), decoder p(o|z), prior p(z),
        switcher p(δ|z), goals G, gains K, u ~ N(K_c(g_c − z), σ_u(z, c)); trained on −ELBO (eq. 14).
      - `mdn_fb`: the same feedback-law component means K_c(g_c − z) on a deterministic z = μ(o),
        trained with the MDN likelihood only (no decoder, no KL terms).
      - `mdn`: eq. 1, free component means μ_c(z) (robomimic / LIBERO GMM head), MDN likelihood.
      - `bc`: deterministic MLP on the encoder trunk, MSE.
    Inputs: `observation.state` and/or `observation.environment_state`, concatenated (normalised) into
    the vector o that the encoder reads and the decoder reconstructs; optionally cameras
    (`observation.image`, `observation.images.*`) and the frame's `task` string (backbones.py).
    """

    # Input / output structure.
    # Observation history length: 1 = the current frame (paper FetchPush); > 1 adds an LSTM over the last
    # n_obs_steps frames to the backbone (paper's writing task), with an observation queue at inference.
    n_obs_steps: int = 1
    n_action_steps: int = 1  # one action per step, as in the paper; LeRobot's helpers read config.n_action_steps

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MEAN_STD,  # o: the decoder reconstructs the normalised state
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,  # u: the action law acts in normalised action units
            "VISUAL": NormalizationMode.IDENTITY,  # images stay in [0, 1]; the encoder applies ImageNet stats
        }
    )

    # Cameras (`observation.image` / `observation.images.*`): one encoder shared by every camera, whose pooled
    # features join the state in o. Names as in LeRobot's ACT / Diffusion where they exist.
    vision_backbone: str = "resnet18"  # torchvision ResNet (ACT / Diffusion: resnet18) or small_cnn (CPU-sized)
    # A LOCAL torchvision state-dict file (ACT's field names a hub weight, which cannot be downloaded here);
    # None = random init.
    pretrained_backbone_weights: str | None = None
    image_feature_dim: int = 64  # features per camera after pooling + projection (part of o: see the README)
    resize_shape: tuple[int, int] | None = None  # (H, W) every camera is resized to by the preprocessor
    # (h, w) window the image encoder reads, random in training and the centre at eval; None = the whole frame.
    crop_shape: tuple[int, int] | None = None
    crop_is_random: bool = True  # the training window is random (False: the centre, as at eval)

    # Task / language conditioning. Off by default, so policies trained before it existed train as they did.
    task_encoder: str = "none"  # none | table (a learned row per dataset task) | text (a frozen local text model)
    task_embedding_dim: int = 32  # width of a task's embedding (text: a learned projection to it)
    task_names: list[str] = field(default_factory=list)  # the table's rows: the dataset's tasks, in task_index order
    # task_encoder=text: a LOCAL folder of a transformers text model (e.g. all-MiniLM-L6-v2), never downloaded. It
    # encodes any string, so instructions the dataset never had are accepted at eval.
    text_encoder_path: str | None = None

    # Model.
    head: str = "latentfb"  # latentfb | mdn_fb | mdn | bc (see class docstring)
    preset: str = "robust"  # which shipped defaults fill the unset fields: robust | paper (PRESET_OVERRIDES)
    n_skills: int = 20  # C: number of skills / mixture components (paper FetchPush: 20)
    latent_dim: int = 16  # S: latent state dimension (paper FetchPush: 16)
    hidden_dims: tuple[int, ...] | None = None  # encoder / decoder MLP widths (paper BC: 2 × 256; HEAD_DEFAULTS)
    std_floor: float = 1e-4  # floor added after softplus to the latent stds (encoder σ, Σ_dec, σ_z)
    # Floor of the action stds σ_u(z, c) / MDN σ_i(z), normalised units (robomimic: 1e-4); 0.05 measured better.
    action_std_floor: float = 0.05
    mdn_tanh_means: bool = False  # mdn only: tanh-bound the component means μ_c(z) (robomimic style)
    # Not in the paper: the authors' follow-up's latent PI controller; an integral cancels a slow disturbance.
    controller: str = "p"  # p | pi (latentfb and mdn_fb; p is the paper's eq. 2)
    integral_window: int = 10  # W: the steps the integral sums, in training windows and in execution alike
    integral_limit: float = 5.0  # anti-windup: each latent dimension of I_c is clamped to ±this

    # Not in the paper (its future work, an automatic skill count): prune a skill whose posterior share falls low.
    skill_prune_mass: float = 0.0  # τ_prune, a share of the posterior mass; 0 = off (the paper's fixed C)
    skill_prune_after: int = 500  # training steps before any skill may be pruned (the running mean warms up)
    # Not in the paper: a training-time warning of FetchPush's closed-loop collapse (evaluation/collapse.py).
    switch_miss_warning: float = 0.16  # a share of training frames in [0, 1); 0 = off

    # Loss (−ELBO of eq. 14; weights default to 1 = the paper's ELBO).
    # Not the authors' code's 10 samples: 1, the VAE default, an unbiased ELBO estimate at a fraction of the cost.
    n_latent_samples: int = 1  # reparameterised z ~ q(z|o) samples per datapoint (authors' code: 10)
    recon_weight: float | None = None  # weight of E_q[log p(o|z)] (paper 1; latentfb default 0.1, HEAD_DEFAULTS)
    action_weight: float = 1.0  # weight of E_q[Σ_c q(δ=c|z,u) log p(u|δ=c,z)]
    kl_z_weight: float | None = None  # weight of KL(q(z|o) ‖ p(z)) (paper 1; latentfb default 0.1, HEAD_DEFAULTS)
    kl_delta_weight: float = 1.0  # weight of E_q[KL(q(δ|z,u) ‖ p(δ|z))]
    # The paper does not say; False won the image_recon tuning run (camera features outweighed the action term).
    recon_cameras: bool = False  # the decoder's target o: the state (False) | state ⊕ camera features (True)
    # Not in the paper: reliability candidates acting in the first steps, where the closed-loop collapse starts.
    kl_warmup_steps: int = 0  # N: KL(z)'s weight × min(1, t / N) at step t; 0 = off (the paper's fixed weight)
    kl_free_bits: float = 0.0  # λ nats per latent dimension, KL(z) = Σ_d max(λ, batch-mean KL_d); 0 = off
    # Not in the paper: goals at k-means centres of the encoder means, so no skill's goal starts far from the data.
    goal_init: str = "random"  # random (G ~ N(0, I)) | kmeans (feedback heads: latentfb, mdn_fb)
    # Not in the paper: an MLP switcher, for the rare stop-at-the-goal decision one linear boundary may not carve.
    switcher_hidden_dims: tuple[int, ...] = ()  # f_switcher's hidden widths; () = the paper's linear layer
    # Not in the paper: KL(δ) frames weighted by skill usage^(−β), so hand-overs to rare skills are not drowned.
    switcher_balance: float = 0.0  # β ≥ 0; 0 = eq. 14's unweighted term, 1 = inverse usage
    # Not in the paper: penalise demo transitions leaving the active goals, so a skill's goal is where it heads.
    goal_descent_weight: float = 0.0  # λ_V ≥ 0; 0 = off (eq. 14 alone)

    # Execution (Algorithm 1).
    sample_latent: bool | None = None  # z ~ q(z|o) instead of its mean μ(o) (Algorithm 1 samples; HEAD_DEFAULTS)
    skill_selection: str = "argmax"  # argmax | sample: how c is drawn from p(δ|z)
    sample_action: bool | None = None  # u ~ N(mean_c, σ_u) instead of the mean (HEAD_DEFAULTS: mdn samples)
    # Not in the paper: hysteresis. Keep the previous step's skill unless the switcher's choice is more than
    # this many nats more likely under p(δ|z); 0 = Algorithm 1's memoryless argmax. Tested in the study (d).
    skill_persistence: float | None = None  # nats (HEAD_DEFAULTS: 1.0 for mdn_fb, 0 for the others)
    # controller=pi: at a skill switch keep the integral's window (the past errors re-read against the new goal, as
    # training sees a window) or reset it (the sum restarts from the switch).
    integral_switch: str = "keep"  # keep | reset

    # Training preset (paper: Adam, lr 1e-4, batch 32; the head defaults were tuned at batch 256).
    optimizer_lr: float | None = None  # Adam learning rate η (HEAD_DEFAULTS: 1e-3 or 3e-4)
    optimizer_weight_decay: float = 0.0  # Adam weight decay
    # The paper does not say: LeRobot's AdamConfig clip, which every model so far was trained with.
    optimizer_grad_clip_norm: float = 10.0  # max ‖∇θ‖₂ per step (LeRobot's default)
    # Not in the paper (one η): the switcher's and the feedback law's own share of η; measured, off.
    switcher_lr_scale: float = 1.0  # η_switcher / η
    feedback_lr_scale: float = 1.0  # η_{G,K} / η (feedback heads: latentfb, mdn_fb)
    # Not in the paper: execute a moving average of the weights, as LeRobot's Diffusion does; measured, off.
    ema_decay: float = 0.0  # d; 0 = off (the paper executes the trained weights)
    # Not in the paper (a constant η): LeRobot's pi0 warm-up and cosine decay; measured, off.
    lr_warmup_steps: int = 0  # linear warm-up steps to η; 0 = none
    lr_decay_steps: int = 0  # cosine decay steps from η to η · lr_final_factor; 0 = constant η (the paper)
    lr_final_factor: float = 0.01  # the decayed lr as a share of η
    # Not in the paper (numerics, not the model): bf16 training GEMMs, the measured route to 2× seeds per hour.
    train_bf16: bool = False  # bf16 autocast of the training forward and backward; False = float32 (the paper's)

    # Hub: off by default, so training never asks for a repo id (LeRobot's default is True).
    push_to_hub: bool = False

    # Checkpoint format of config.json (a checkpoint without the field predates it and has format 1's layout).
    format_version: int = FORMAT_VERSION

    def __post_init__(self):
        super().__post_init__()
        if self.head not in HEADS:
            raise LatentFBError("policy.head", f"one of {HEADS}", repr(self.head), "pass --policy.head=latentfb")
        if self.push_to_hub and not self.repo_id:  # at parse time: before training, not after it
            raise LatentFBError("policy.repo_id", "a hub repo id when policy.push_to_hub=true", repr(self.repo_id),
                                "pass --policy.repo_id=<user>/<name>, or --policy.push_to_hub=false")  # fmt: skip
        if self.format_version != FORMAT_VERSION:
            raise LatentFBError(
                "format_version", f"checkpoint format {FORMAT_VERSION} (this lerobot-latentfb)",
                repr(self.format_version),
                "load it with the lerobot-latentfb release that wrote it"
                if isinstance(self.format_version, int) and self.format_version > FORMAT_VERSION
                else "convert the checkpoint (see the README's 'Checkpoint format' notes)",
            )  # fmt: skip
        if self.preset not in PRESET_OVERRIDES:
            raise LatentFBError("policy.preset", f"one of {tuple(PRESET_OVERRIDES)}", repr(self.preset),
                                "pass --policy.preset=robust (or paper)")  # fmt: skip
        shipped = {**HEAD_DEFAULTS[self.head], **PRESET_OVERRIDES[self.preset].get(self.head, {})}
        for key, value in shipped.items():  # None = the head's shipped default under the preset
            if getattr(self, key) is None:
                setattr(self, key, value)
        self.hidden_dims = tuple(self.hidden_dims)
        checks = {
            "policy.n_skills": (self.n_skills, 1),
            "policy.latent_dim": (self.latent_dim, 1),
            "policy.n_latent_samples": (self.n_latent_samples, 1),
            "policy.lr_warmup_steps": (self.lr_warmup_steps, 0),
            "policy.lr_decay_steps": (self.lr_decay_steps, 0),
            "policy.kl_warmup_steps": (self.kl_warmup_steps, 0),
        }
        for key, (value, low) in checks.items():
            if not isinstance(value, int) or value < low:
                raise LatentFBError(key, f"an integer ≥ {low}", repr(value), f"pass --{key}=<int ≥ {low}>")
        if not (isinstance(self.ema_decay, int | float) and 0.0 <= self.ema_decay < 1.0):
            raise LatentFBError("policy.ema_decay", "a float in [0, 1) (0 = no moving average)", repr(self.ema_decay),
                                "pass e.g. --policy.ema_decay=0.999, or 0 to execute the trained weights")  # fmt: skip
        if not isinstance(self.train_bf16, bool):
            raise LatentFBError("policy.train_bf16", "true or false", repr(self.train_bf16),
                                "pass --policy.train_bf16=false (float32) or true")  # fmt: skip
        if not (isinstance(self.lr_final_factor, int | float) and 0.0 < self.lr_final_factor <= 1.0):
            raise LatentFBError("policy.lr_final_factor", "a share of η in (0, 1]", repr(self.lr_final_factor),
                                "pass e.g. --policy.lr_final_factor=0.01")  # fmt: skip
        for key in ("std_floor", "action_std_floor"):
            if not getattr(self, key) > 0:
                raise LatentFBError(
                    f"policy.{key}", "a positive float", repr(getattr(self, key)), f"pass e.g. --policy.{key}=1e-4"
                )
        if not (isinstance(self.optimizer_grad_clip_norm, int | float) and self.optimizer_grad_clip_norm > 0):
            raise LatentFBError("policy.optimizer_grad_clip_norm", "a positive float (the largest gradient norm a step "
                                "applies)", repr(self.optimizer_grad_clip_norm),
                                "pass e.g. --policy.optimizer_grad_clip_norm=10 (LeRobot's default)")  # fmt: skip
        for key in ("switcher_lr_scale", "feedback_lr_scale"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and value > 0):
                raise LatentFBError(f"policy.{key}", "a positive share of optimizer_lr", repr(value),
                                    f"pass e.g. --policy.{key}=0.1, or 1 for one η")  # fmt: skip
        if self.feedback_lr_scale != 1.0 and self.head not in ("latentfb", "mdn_fb"):
            raise LatentFBError("policy.feedback_lr_scale", "1 unless the head has goals and gains (latentfb, mdn_fb)",
                                repr(self.feedback_lr_scale),
                                "drop --policy.feedback_lr_scale, or pass --policy.head=latentfb")  # fmt: skip
        if not self.hidden_dims or any(h < 1 for h in self.hidden_dims):
            raise LatentFBError(
                "policy.hidden_dims",
                "a non-empty list of positive ints",
                repr(self.hidden_dims),
                "pass e.g. --policy.hidden_dims='[256,256]'",
            )
        if self.skill_selection not in SKILL_SELECTIONS:
            raise LatentFBError(
                "policy.skill_selection",
                f"one of {SKILL_SELECTIONS}",
                repr(self.skill_selection),
                "pass --policy.skill_selection=argmax",
            )
        if not (isinstance(self.skill_persistence, int | float) and self.skill_persistence >= 0):
            raise LatentFBError(
                "policy.skill_persistence", "a margin ≥ 0 in nats", repr(self.skill_persistence),
                "pass --policy.skill_persistence=0 (Algorithm 1) or e.g. 1.0",
            )  # fmt: skip
        for key in ("recon_weight", "action_weight", "kl_z_weight", "kl_delta_weight"):
            if getattr(self, key) < 0:
                raise LatentFBError(f"policy.{key}", "a weight ≥ 0", repr(getattr(self, key)), "use 1.0")
        if not isinstance(self.n_obs_steps, int) or self.n_obs_steps < 1:
            raise LatentFBError(
                "policy.n_obs_steps", "an integer ≥ 1", repr(self.n_obs_steps), "pass --policy.n_obs_steps=1"
            )
        self.check_controller()
        self.check_pruning()
        self.check_early_training()
        if self.n_action_steps != 1 or not isinstance(self.n_action_steps, int):
            raise LatentFBError("policy.n_action_steps", "1 (one action per step, as in the paper)",
                                repr(self.n_action_steps), "pass --policy.n_action_steps=1")  # fmt: skip
        if self.vision_backbone not in VISION_BACKBONES:
            raise LatentFBError("policy.vision_backbone", f"one of {VISION_BACKBONES}", repr(self.vision_backbone),
                                "pass --policy.vision_backbone=resnet18")  # fmt: skip
        if self.task_encoder not in TASK_ENCODERS:
            raise LatentFBError("policy.task_encoder", f"one of {TASK_ENCODERS}", repr(self.task_encoder),
                                "pass --policy.task_encoder=table (or none)")  # fmt: skip
        if self.task_encoder == "text" and not self.text_encoder_path:
            raise LatentFBError("policy.text_encoder_path", "a local text-model folder with task_encoder=text",
                                repr(self.text_encoder_path), "pass --policy.text_encoder_path=<folder>, or "
                                "--policy.task_encoder=table")  # fmt: skip
        if self.crop_shape is not None:
            self.crop_shape = tuple(self.crop_shape)
        if self.resize_shape is not None:
            self.resize_shape = tuple(self.resize_shape)
            if len(self.resize_shape) != 2 or min(self.resize_shape) < 8:
                raise LatentFBError("policy.resize_shape", "(H, W), both ≥ 8", repr(self.resize_shape),
                                    "pass e.g. --policy.resize_shape='[96,96]'")  # fmt: skip

    def check_early_training(self) -> None:
        """KL warm-up and free bits need latentfb's KL(z); k-means goals need goals (a feedback head)."""
        if not (isinstance(self.kl_free_bits, int | float) and self.kl_free_bits >= 0):
            raise LatentFBError("policy.kl_free_bits", "nats ≥ 0 per latent dimension", repr(self.kl_free_bits),
                                "pass e.g. --policy.kl_free_bits=0.5 (0 = off)")  # fmt: skip
        if not (isinstance(self.switcher_balance, int | float) and self.switcher_balance >= 0):
            raise LatentFBError("policy.switcher_balance", "β ≥ 0", repr(self.switcher_balance),
                                "pass e.g. --policy.switcher_balance=0.5 (0 = off)")  # fmt: skip
        if not (isinstance(self.goal_descent_weight, int | float) and math.isfinite(self.goal_descent_weight)
                and self.goal_descent_weight >= 0):  # fmt: skip
            raise LatentFBError("policy.goal_descent_weight", "λ_V ≥ 0 (finite)", repr(self.goal_descent_weight),
                                "pass e.g. --policy.goal_descent_weight=1 (0 = off)")  # fmt: skip
        if self.goal_descent_weight and (self.head not in ("latentfb", "mdn_fb") or self.controller != "p"
                                         or self.n_obs_steps > 1 or self.uses_task):  # fmt: skip
            raise LatentFBError("policy.goal_descent_weight", "0 unless a feedback head (latentfb, mdn_fb) with the P "
                                "law, without a history or a task encoder",
                                f"{self.goal_descent_weight!r} with head={self.head!r}, "
                                f"controller={self.controller!r}, n_obs_steps={self.n_obs_steps}, "
                                f"task_encoder={self.task_encoder!r}",
                                "drop --policy.goal_descent_weight, or train latentfb with controller=p, "
                                "n_obs_steps=1 and no task")  # fmt: skip
        for key in ("kl_warmup_steps", "kl_free_bits", "switcher_balance"):
            if getattr(self, key) and self.head != "latentfb":
                raise LatentFBError(f"policy.{key}", "0 unless head=latentfb (its KL(z), KL(δ) terms)",
                                    repr(getattr(self, key)),
                                    f"drop --policy.{key}, or pass --policy.head=latentfb")  # fmt: skip
        self.switcher_hidden_dims = tuple(self.switcher_hidden_dims)
        if any(not isinstance(w, int) or w < 1 for w in self.switcher_hidden_dims):
            raise LatentFBError("policy.switcher_hidden_dims", "positive integer widths (() = one linear layer)",
                                repr(self.switcher_hidden_dims),
                                "pass e.g. --policy.switcher_hidden_dims='[64]'")  # fmt: skip
        if self.switcher_hidden_dims and self.head == "bc":
            raise LatentFBError("policy.switcher_hidden_dims", "() with head=bc (it has no switcher)",
                                repr(self.switcher_hidden_dims),
                                "drop --policy.switcher_hidden_dims, or pick a skill head")  # fmt: skip
        if self.goal_init not in GOAL_INITS:
            raise LatentFBError("policy.goal_init", f"one of {GOAL_INITS}", repr(self.goal_init),
                                "pass --policy.goal_init=random (or kmeans)")  # fmt: skip
        if self.goal_init == "kmeans" and self.head not in ("latentfb", "mdn_fb"):
            raise LatentFBError("policy.goal_init", "random unless the head has goals (latentfb, mdn_fb)",
                                repr(self.goal_init),
                                "drop --policy.goal_init, or pass --policy.head=latentfb")  # fmt: skip

    def check_pruning(self) -> None:
        """Skill pruning: a share in [0, 1) on a skill head, and a warm-up of ≥ 0 steps."""
        if not (isinstance(self.skill_prune_mass, int | float) and 0 <= self.skill_prune_mass < 1):
            raise LatentFBError("policy.skill_prune_mass", "a share of the posterior mass in [0, 1)",
                                repr(self.skill_prune_mass),
                                "pass e.g. --policy.skill_prune_mass=0.05 (0 = off)")  # fmt: skip
        if self.skill_prune_mass > 0 and self.head == "bc":
            raise LatentFBError("policy.skill_prune_mass", "0 with head=bc (it has no skills to prune)",
                                repr(self.skill_prune_mass),
                                "drop --policy.skill_prune_mass, or pick a skill head")  # fmt: skip
        if not (isinstance(self.switch_miss_warning, int | float) and 0 <= self.switch_miss_warning < 1):
            raise LatentFBError("policy.switch_miss_warning", "a share of training frames in [0, 1)",
                                repr(self.switch_miss_warning),
                                "pass e.g. --policy.switch_miss_warning=0.2 (0 = off)")  # fmt: skip
        if not isinstance(self.skill_prune_after, int) or self.skill_prune_after < 0:
            raise LatentFBError("policy.skill_prune_after", "an integer ≥ 0 (training steps)",
                                repr(self.skill_prune_after), "pass e.g. --policy.skill_prune_after=500")  # fmt: skip

    def check_controller(self) -> None:
        """The PI controller's settings: a feedback head, a whole window ≥ 1, a positive clamp, no LSTM history."""
        if self.controller not in CONTROLLERS:
            raise LatentFBError("policy.controller", f"one of {CONTROLLERS}", repr(self.controller),
                                "pass --policy.controller=p (eq. 2) or pi")  # fmt: skip
        if self.integral_switch not in INTEGRAL_SWITCHES:
            raise LatentFBError("policy.integral_switch", f"one of {INTEGRAL_SWITCHES}", repr(self.integral_switch),
                                "pass --policy.integral_switch=keep")  # fmt: skip
        if self.controller == "p":
            return
        if self.head not in ("latentfb", "mdn_fb"):
            raise LatentFBError("policy.controller", "pi with a feedback head (latentfb, mdn_fb): the integral "
                                "acts on the goals g_c", f"head {self.head!r}", "pass --policy.head=latentfb "
                                "or --policy.controller=p")  # fmt: skip
        if not isinstance(self.integral_window, int) or self.integral_window < 1:
            raise LatentFBError("policy.integral_window", "an integer ≥ 1", repr(self.integral_window),
                                "pass e.g. --policy.integral_window=10")  # fmt: skip
        if not self.integral_limit > 0:
            raise LatentFBError("policy.integral_limit", "a positive clamp", repr(self.integral_limit),
                                "pass e.g. --policy.integral_limit=5")  # fmt: skip
        if self.n_obs_steps > 1:
            raise LatentFBError("policy.n_obs_steps", "1 with controller=pi (its window is the integral's, not an "
                                "LSTM history)", repr(self.n_obs_steps), "pass --policy.n_obs_steps=1")  # fmt: skip

    @property
    def window_steps(self) -> int:
        """Frames per training sample: the LSTM history, the PI integral's window, the goal-descent pair, or 1."""
        if self.controller == "pi":
            return self.integral_window
        return 2 if self.goal_descent_weight else self.n_obs_steps

    @property
    def has_skills(self) -> bool:
        return self.head != "bc"

    @property
    def state_keys(self) -> list[str]:
        """The low-dimensional inputs, in the fixed order they are concatenated into o."""
        return [k for k in (OBS_STATE, OBS_ENV_STATE) if k in self.input_features]

    @property
    def image_keys(self) -> list[str]:
        """The cameras, in the fixed order their features are concatenated."""
        return sorted(k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL)

    @property
    def image_shape(self) -> tuple[int, int, int] | None:
        """(3, H, W) that every camera arrives in after the preprocessor; None without cameras."""
        if not self.image_keys:
            return None
        shape = tuple(self.input_features[self.image_keys[0]].shape)
        return (shape[0], *self.resize_shape) if self.resize_shape else shape

    @property
    def uses_task(self) -> bool:
        return self.task_encoder != "none"

    @property
    def state_dim(self) -> int:
        return sum(self.input_features[k].shape[0] for k in self.state_keys)

    @property
    def obs_dim(self) -> int:
        """Width of o, what the trunk reads beside the task: the state, then each camera's features."""
        return self.state_dim + len(self.image_keys) * self.image_feature_dim

    @property
    def recon_dim(self) -> int:
        """Width of what the decoder p(o|z) reconstructs: o, or the state alone with recon_cameras=False."""
        return self.obs_dim if self.recon_cameras else self.state_dim

    @property
    def action_dim(self) -> int:
        return self.output_features[ACTION].shape[0]

    def validate_features(self) -> None:
        """Called by the policy's __init__ (LeRobot never calls it)."""
        if ACTION not in self.output_features:
            raise LatentFBError(
                "output_features",
                f"an '{ACTION}' feature",
                f"keys {sorted(self.output_features)}",
                "use a dataset with an 'action' feature (or set policy.output_features)",
            )
        if not self.state_keys and not self.image_keys:
            raise LatentFBError(
                "input_features",
                f"'{OBS_STATE}', '{OBS_ENV_STATE}' and/or camera features ('observation.images.*')",
                f"keys {sorted(self.input_features)}",
                "use a dataset with a low-dimensional state or a camera feature",
            )
        if self.goal_descent_weight and self.image_keys:
            raise LatentFBError("policy.goal_descent_weight", "0 with cameras (the pair of frames is read on the state "
                                "alone)", f"{self.goal_descent_weight!r} with cameras {self.image_keys}",
                                "drop --policy.goal_descent_weight")  # fmt: skip
        shapes = {k: tuple(self.input_features[k].shape) for k in self.image_keys}
        for key, shape in shapes.items():
            if len(shape) != 3 or shape[0] != 3:
                raise LatentFBError(key, "an RGB camera feature of shape (3, H, W)", f"shape {shape}",
                                    "store camera frames as RGB images in the dataset")  # fmt: skip
        if len({s[1:] for s in shapes.values()}) > 1 and self.resize_shape is None:
            raise LatentFBError("policy.resize_shape", "one (H, W) for every camera (they share one encoder)",
                                f"camera shapes {shapes}", "pass e.g. --policy.resize_shape='[96,96]'")  # fmt: skip
        if self.crop_shape is not None and shapes:
            frame = self.image_shape[1:]
            if len(self.crop_shape) != 2 or not all(1 <= c <= f for c, f in zip(self.crop_shape, frame, strict=True)):
                raise LatentFBError("policy.crop_shape", f"(h, w) within the camera frame {frame} (after resize)",
                                    repr(self.crop_shape), f"pass e.g. --policy.crop_shape='[{frame[0] * 7 // 8},"
                                    f"{frame[1] * 7 // 8}]'")  # fmt: skip
        if (self.image_keys or self.uses_task) and self.n_obs_steps > 1:
            raise LatentFBError("policy.n_obs_steps", "1 with cameras or task conditioning (the history "
                                "encoder reads state vectors only)", repr(self.n_obs_steps),
                                "pass --policy.n_obs_steps=1")  # fmt: skip
        if (self.image_keys or self.uses_task) and self.controller == "pi":
            raise LatentFBError("policy.controller", "p with cameras or task conditioning (the PI windows are "
                                "state vectors only, for now)", repr(self.controller),
                                "pass --policy.controller=p")  # fmt: skip
        for key in self.state_keys + [ACTION]:
            feature = self.input_features.get(key) or self.output_features[key]
            if len(feature.shape) != 1:
                raise LatentFBError(
                    key,
                    "a 1-D feature shape (D,)",
                    f"shape {tuple(feature.shape)}",
                    "flatten the feature when creating the dataset",
                )
        if self.output_features[ACTION].type is not FeatureType.ACTION:
            raise LatentFBError(
                ACTION,
                "FeatureType.ACTION",
                str(self.output_features[ACTION].type),
                "declare the action feature as an action",
            )

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay,
                          grad_clip_norm=self.optimizer_grad_clip_norm)  # fmt: skip

    def get_scheduler_preset(self) -> LRSchedulerConfig | None:
        """None (a constant η, the paper) unless a warm-up or a decay is set: then LeRobot's pi0 schedule."""
        if self.lr_warmup_steps == 0 and self.lr_decay_steps == 0:
            return None
        if self.lr_decay_steps == 0:
            return ConstantWithWarmupSchedulerConfig(num_warmup_steps=self.lr_warmup_steps)
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=self.lr_warmup_steps, num_decay_steps=self.lr_decay_steps,
            peak_lr=self.optimizer_lr, decay_lr=self.optimizer_lr * self.lr_final_factor,
        )  # fmt: skip

    @property
    def observation_delta_indices(self) -> list[int] | None:
        return list(range(1 - self.window_steps, 1)) if self.window_steps > 1 else None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
