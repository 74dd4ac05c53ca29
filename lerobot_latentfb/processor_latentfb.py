"""Pre/post-processors: LeRobot's default chain (normalise in, unnormalise out), with features and stats checked.

LeRobot leaves a feature without stats unnormalised and says nothing (LeRobot #3674: a silent 0%
success); here that is an error at construction time. So is a config without features: LeRobot's normaliser copies
its features when it is built, so processors built before `make_policy` fills them (the order of LeRobot's own
`test_policy`) would normalise nothing, ever. The processor factory gets stats, never the dataset's features, and
stats cannot say which keys the policy reads or a camera's shape, so the features are not guessed from them.
"""

from typing import Any

import torch
from lerobot.configs import NormalizationMode, PolicyFeature, PreTrainedConfig
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors
from lerobot.processor.hil_processor import ImageCropResizeProcessorStep
from lerobot.processor.normalize_processor import NormalizerProcessorStep

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError

REQUIRED_STATS = {
    NormalizationMode.MEAN_STD: ("mean", "std"),
    NormalizationMode.MIN_MAX: ("min", "max"),
    NormalizationMode.QUANTILES: ("q01", "q99"),
    NormalizationMode.QUANTILE10: ("q10", "q90"),
}


def check_features(config: LatentFBConfig) -> None:
    """The config knows its input and output features: the normaliser is built over exactly those."""
    for name in ("input_features", "output_features"):
        if not getattr(config, name):
            raise LatentFBError(
                f"policy.{name}",
                "the dataset's features, which the processors normalise (make_policy sets them from ds_meta)",
                "none: the processors would normalise nothing",
                "build the processors after make_policy(config, ds_meta=dataset.meta), or set input_features and "
                "output_features from lerobot.utils.feature_utils.dataset_to_policy_features(dataset.meta.features)",
            )


def stats_needed(config: PreTrainedConfig, feature: PolicyFeature) -> tuple[str, ...]:
    """The stats `feature`'s normalisation mode reads under `config.normalization_mapping` (none for IDENTITY)."""
    return REQUIRED_STATS.get(config.normalization_mapping.get(feature.type.name, NormalizationMode.IDENTITY), ())


def check_stats(config: LatentFBConfig, dataset_stats: dict[str, dict[str, Any]] | None) -> None:
    """Every normalised input and output feature needs its statistics."""
    features = {**config.input_features, **config.output_features}
    for key, feature in features.items():
        mode = config.normalization_mapping.get(feature.type.name, NormalizationMode.IDENTITY)
        needed = stats_needed(config, feature)
        have = (dataset_stats or {}).get(key, {})
        missing = [s for s in needed if s not in have]
        if missing:
            raise LatentFBError(
                f"dataset_stats['{key}']",
                f"{list(needed)} for {mode.value} normalisation",
                f"keys {sorted(have)}" if have else "no stats for this key",
                "build the processors from the dataset's meta.stats (lerobot-train does this); with a rename_map, "
                "rename the stats' keys too (lerobot.processor.rename_processor.rename_stats); or set "
                f"policy.normalization_mapping['{feature.type.name}']=IDENTITY",
            )


def make_latentfb_pre_post_processors(
    config: LatentFBConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """rename → batch → device → [resize cameras] → normalise; unnormalise → cpu (LeRobot's default chain).

    With `resize_shape`, LeRobot's own ImageCropResizeProcessorStep resizes every camera before the
    normaliser, so a policy trained on 96² frames runs on an env that renders 480² (the same torchvision
    resize that `latentfb-collect --image_size` applies when it records).
    """
    check_features(config)
    check_stats(config, dataset_stats)
    pre, post = make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
    if config.resize_shape is not None and config.image_keys:
        at = next(i for i, step in enumerate(pre.steps) if isinstance(step, NormalizerProcessorStep))
        pre.steps.insert(at, ImageCropResizeProcessorStep(resize_size=tuple(config.resize_shape)))
    return pre, post
