"""The one checkpoint loader: any LeRobot checkpoint (latentfb, ACT, Diffusion, ...) through LeRobot's factory, as
lerobot-eval does, checked against its own saved normaliser stats and against the env it will run in (evaluators)
or, for the dataset analyses, against being a skill head."""

import contextlib
import copy
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.configs import FeatureType, NormalizationMode, PolicyFeature, PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import env_to_policy_features
from lerobot.policies import PreTrainedPolicy, make_policy, make_pre_post_processors
from lerobot.policies.factory import get_policy_class
from lerobot.processor import PolicyProcessorPipeline
from safetensors.torch import load_file

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.processor_latentfb import REQUIRED_STATS, stats_needed

CONFIG_FILE = "config.json"
# Where lerobot-train puts the newest checkpoint of an output_dir.
LAST_CHECKPOINT = Path("checkpoints/last/pretrained_model")
PREPROCESSOR_FILE, POSTPROCESSOR_FILE = "policy_preprocessor.json", "policy_postprocessor.json"
# LeRobot's (un)normaliser step of each saved processor (processor/normalize_processor.py), by registry name
NORMALIZER_STEPS = {PREPROCESSOR_FILE: "normalizer_processor", POSTPROCESSOR_FILE: "unnormalizer_processor"}


_CONFIGS: dict[tuple[str, int], PreTrainedConfig] = {}  # config_of's cache: (config.json path, its mtime) → config


def config_of(path: str | Path) -> PreTrainedConfig:
    """`PreTrainedConfig.from_pretrained(path)` (a checkpoint folder), read once per process and file version: draccus
    builds a help string for every field on each read (~0.3 s for latentfb's config), and a sweep reads the same
    checkpoint once per arm. A copy each call, so a caller's edits (device, pretrained_path) stay its own."""
    config_file = Path(path) / CONFIG_FILE
    key = (str(config_file.resolve()), config_file.stat().st_mtime_ns)
    if key not in _CONFIGS:
        _CONFIGS[key] = PreTrainedConfig.from_pretrained(path)
    return copy.deepcopy(_CONFIGS[key])


@dataclass
class LoadedPolicy:
    """A policy with its own saved pre/post-processors (normaliser stats included)."""

    path: Path
    policy: PreTrainedPolicy
    preprocessor: PolicyProcessorPipeline
    postprocessor: PolicyProcessorPipeline

    @property
    def config(self) -> PreTrainedConfig:
        return self.policy.config


def resolve_checkpoint(path: str | Path, flag: str = "policy_paths") -> Path:
    """The `pretrained_model` folder for `path`, which may also be a lerobot-train output_dir.

    `flag` names the command-line option the path came from, for the error message.
    """
    path = Path(path)
    for candidate in (path, path / LAST_CHECKPOINT):
        if (candidate / CONFIG_FILE).is_file():
            return candidate
    raise LatentFBError(
        flag,
        f"a local pretrained_model folder with {CONFIG_FILE}",
        f"{path} (no {CONFIG_FILE} there or under {LAST_CHECKPOINT})",
        "pass <train output_dir>/checkpoints/<step>/pretrained_model",
    )


def check_features(name: str, policy_cfg: PreTrainedConfig, env_cfg: EnvConfig) -> None:
    """Raise a LatentFBError naming every policy input/output key the env does not provide (or shapes)."""
    env_features = env_to_policy_features(env_cfg)
    wanted: dict[str, PolicyFeature] = {**policy_cfg.input_features, **policy_cfg.output_features}
    bad = {
        key: ft
        for key, ft in wanted.items()
        if key not in env_features or not same_shape(policy_cfg, ft, env_features[key])
    }
    if bad:
        expected = {key: tuple(ft.shape) for key, ft in bad.items()}
        found = {key: tuple(ft.shape) for key, ft in env_features.items()}
        raise LatentFBError(
            f"policy {name!r} features {sorted(bad)}",
            f"env {env_cfg.type!r} to provide {expected}",
            f"env features {found}",
            "evaluate on the env (and --env.* options) the policy was trained for",
        )


def same_shape(policy_cfg: PreTrainedConfig, wanted: PolicyFeature, given: PolicyFeature) -> bool:
    """Equal shapes; a camera of another (H, W) also fits a policy whose preprocessor resizes (`resize_shape`)."""
    if tuple(wanted.shape) == tuple(given.shape):
        return True
    resizes = wanted.type is FeatureType.VISUAL and getattr(policy_cfg, "resize_shape", None) is not None
    return resizes and given.type is FeatureType.VISUAL and wanted.shape[0] == given.shape[0]


def state_keys(policy_cfg: PreTrainedConfig) -> list[str]:
    """The policy's non-image observation keys (`observation.state`, `observation.environment_state`...)."""
    return sorted(k for k, ft in policy_cfg.input_features.items() if ft.type in (FeatureType.STATE, FeatureType.ENV))


def saved_normalizers(path: Path, processor_file: str) -> list[tuple[dict, dict[str, dict[str, np.ndarray]]]]:
    """(config, stats) of every LeRobot (un)normaliser step in a checkpoint's saved `processor_file`.

    A step's config holds its `features` and `norm_map`; its stats are the `.safetensors` file named by its
    `state_file`, flattened to `"<feature key>.<stat>"`, read back here as `{feature key: {stat: array}}`.
    """
    found = []
    for step in json.loads((path / processor_file).read_text())["steps"]:
        if step.get("registry_name") != NORMALIZER_STEPS[processor_file]:
            continue
        stats: dict[str, dict[str, np.ndarray]] = {}
        if step.get("state_file"):
            for flat_key, tensor in load_file(path / step["state_file"]).items():
                key, stat = flat_key.rsplit(".", 1)
                stats.setdefault(key, {})[stat] = tensor.numpy()
        found.append((step.get("config", {}), stats))
    return found


def check_normalizer_stats(name: str, path: Path, cfg: PreTrainedConfig) -> None:
    """Raise a LatentFBError for the first feature a checkpoint's saved (un)normaliser normalises without the
    stats its mode reads (`REQUIRED_STATS`), and for the first feature `cfg` normalises that the saved normaliser
    (inputs and action) or unnormaliser (action) does not hold at all.

    LeRobot passes such a feature through unnormalised and says nothing (LeRobot #3674: a silent 0% success);
    the latentfb processors check their stats when they are built, but a saved ACT or Diffusion checkpoint, one
    whose processors were built before its features were known, or one whose stats files were edited, is only ever
    checked here.
    """
    wanted = {PREPROCESSOR_FILE: {**cfg.input_features, **cfg.output_features}, POSTPROCESSOR_FILE: cfg.output_features}
    for processor_file in NORMALIZER_STEPS:
        if not (path / processor_file).is_file():
            continue  # make_pre_post_processors names a missing processor itself
        saved = saved_normalizers(path, processor_file)
        for config, stats in saved:
            norm_map = config.get("norm_map", {})
            for key, feature in config.get("features", {}).items():
                mode = NormalizationMode(norm_map.get(feature["type"], NormalizationMode.IDENTITY.value))
                needed, have = REQUIRED_STATS.get(mode, ()), stats.get(key, {})
                if any(stat not in have for stat in needed):
                    raise LatentFBError(
                        f"normaliser stats[{key!r}] of policy {name!r}",
                        f"{list(needed)} ({mode.value} normalisation of its {feature['type']} feature, "
                        f"{NORMALIZER_STEPS[processor_file]} of {processor_file})",
                        f"stats {sorted(have)}" if have else f"no stats for it in {path}",
                        "retrain (lerobot-train saves the dataset's meta/stats.json with the processors) or "
                        "re-save the checkpoint's processors with stats for every feature",
                    )
        held = {key for config, _ in saved for key in config.get("features", {})}
        for key, feature in wanted[processor_file].items():
            if stats_needed(cfg, feature) and key not in held:
                raise LatentFBError(
                    f"{NORMALIZER_STEPS[processor_file]} features of policy {name!r}",
                    f"{key!r}, which its config normalises ({feature.type.name})",
                    f"features {sorted(held)} in {path / processor_file}",
                    "rebuild the processors after make_policy has set the config's features (LeRobot's "
                    "test_policy order builds them first, over none) and save them again, or retrain",
                )


def check_skill_head(cfg: PreTrainedConfig, flag: str) -> None:
    """Skills (z, p(δ|z), q(δ|z,u)) exist for the latentfb skill heads only, not for `bc` or other policies."""
    from lerobot_latentfb.configuration_latentfb import LatentFBConfig

    if not isinstance(cfg, LatentFBConfig) or not cfg.has_skills:
        found = f"head {cfg.head!r}" if isinstance(cfg, LatentFBConfig) else f"type {cfg.type!r}"
        raise LatentFBError(
            flag,
            "a latentfb checkpoint with a skill head (latentfb, mdn_fb, mdn)",
            found,
            "skills exist only for skill heads; train with --policy.head=latentfb",
        )


def load_policy(
    name: str, path: str | Path, env_cfg: EnvConfig | None, device: str | None = None, skills: bool = False
) -> LoadedPolicy:
    """Load a checkpoint as lerobot-eval does (config type → class, saved processors), in eval mode.

    With `env_cfg`: its features are checked against the env first, and the policy is made by `make_policy`
    for that env. Without (the dataset analyses): the class `from_pretrained`. `skills`: a skill head only.
    """
    flag = "policy.path" if env_cfg is None else "policy_paths"
    path = resolve_checkpoint(path, flag)
    cfg = config_of(path)
    cfg.pretrained_path = path
    if device is not None:
        cfg.device = device
    # ACT, Diffusion and VQ-BeT build their camera backbone with the torchvision weights the config names
    # (LeRobot's default: ImageNet's), a download on every load that model.safetensors then overwrites, and a
    # crash offline. The checkpoint holds the trained backbone; the random init draws the same numbers either way.
    if getattr(cfg, "pretrained_backbone_weights", None) is not None:
        cfg.pretrained_backbone_weights = None
    if skills:
        check_skill_head(cfg, flag)
    if env_cfg is not None:
        # Before make_policy, which overwrites output_features with the env's and loads weights non-strictly.
        check_features(name, cfg, env_cfg)
    check_normalizer_stats(name, path, cfg)
    # LeRobot prints "Loading weights from local directory" on every load: one line per arm in a sweep's output
    with contextlib.redirect_stdout(io.StringIO()):
        if env_cfg is not None:
            policy = make_policy(cfg=cfg, env_cfg=env_cfg)
        else:
            policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=cfg,
        pretrained_path=str(path),
        preprocessor_overrides={"device_processor": {"device": str(policy.config.device)}},
    )
    return LoadedPolicy(path, policy, preprocessor, postprocessor)
