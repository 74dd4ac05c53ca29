"""The paper's FetchPush experiments (§IV-D, Tables IV–VI, Fig. 5) as one reproducible pipeline.

collect clean and DART expert demos → train every variant at its head's shipped defaults (HEAD_DEFAULTS, chosen
by the study) to its held-out plateau → evaluate all of them with `evaluate_robustness` on the same episode seeds
at every noise scale, the noise std being the clean demos' → aggregate over training seeds → RESULTS.md + PNGs.
The collect/train/evaluate steps and their cache are `pipeline`'s, shared with the study: quick and study use
the same protocol, so they share their models.
"""

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_latentfb.configuration_latentfb import HEAD_DEFAULTS
from lerobot_latentfb.evaluation.pipeline import (
    Arm,
    Protocol,
    collect_both,
    evaluate_all,
    open_cache,
    shipped,
    train_all,
    training_summary,
)  # fmt: skip
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.training import Plateau


@dataclass(frozen=True)
class Run:
    """One trained model: a head, its number of skills, a data fraction and a training seed."""

    head: str
    n_skills: int
    fraction: float
    seed: int

    @property
    def name(self) -> str:
        return f"{self.head}_C{self.n_skills}_f{int(self.fraction * 100)}_s{self.seed}"

    @property
    def arm(self) -> Arm:
        """The pipeline's arm: this head at its shipped defaults with `n_skills`, trained on the DART demos."""
        return shipped(self.head, "dart", self.fraction, **({"n_skills": self.n_skills} if self.head != "bc" else {}))


@dataclass
class Preset:
    """Sizes of one benchmark run (`demo`, `quick`, `full`)."""

    n_demos: int  # expert episodes attempted (training seeds 0 … n_demos − 1); failures are dropped
    skills_grid: tuple[int, ...]  # (a) number of skills for mdn and latentfb
    fractions: tuple[float, ...]  # (b) training-set fractions for bc, mdn(10), latentfb(20)
    seeds: tuple[int, ...]  # training seeds (the paper: 5 models per setting)
    noise_scales: tuple[float, ...]
    n_eval_episodes: int  # per scale; the same seeds for every model and scale
    experiments: tuple[str, ...] = ("skills", "fractions", "ablation")
    workers: int = 2  # parallel training / evaluation processes (one torch thread each)
    execution_noise: float = 0.3  # DART demos: execution-noise std while collecting (the study's coverage finding)
    val_fraction: float = 0.1  # last episodes held out for the plateau criterion
    batch_size: int = 256
    plateau: Plateau = Plateau()  # train until held-out loss and action error stop improving

    @property
    def protocol(self) -> Protocol:
        return Protocol(self.n_demos, self.execution_noise, self.val_fraction, self.batch_size, self.plateau)


PAPER_SCALES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
QUICK_SCALES = (0.0, 0.1, 0.2, 0.3)
# The demo's budget (a fresh clone, minutes): 300 demos and a shorter plateau window, capped at 8000 steps; its
# report says which model hit the cap.
DEMO_PLATEAU = Plateau(eval_every=500, patience=4, min_steps=2000, max_steps=8000)
PRESETS = {
    "demo": Preset(300, (), (), (0,), QUICK_SCALES, 50, ("demo",), plateau=DEMO_PLATEAU),
    "quick": Preset(1000, (10, 20), (0.25, 1.0), (0, 1, 2), QUICK_SCALES, 100),
    "full": Preset(2000, (5, 10, 20, 100), (0.25, 0.5, 0.75, 1.0), (0, 1, 2, 3, 4), PAPER_SCALES, 100),
}  # fmt: skip
EVAL_SEED = 200_000  # evaluation episodes share no seed with the training demos or the tuning runs


def plan(preset: Preset) -> dict[str, list[Run]]:
    """Which runs each experiment needs; identical runs are shared between experiments."""
    runs: dict[str, list[Run]] = {}
    for seed in preset.seeds:
        if "demo" in preset.experiments:
            runs.setdefault("demo", []).extend([Run("latentfb", 20, 1.0, seed), Run("mdn", 20, 1.0, seed)])
        if "skills" in preset.experiments:
            runs.setdefault("skills", []).extend(
                Run(head, c, 1.0, seed) for head in ("mdn", "latentfb") for c in preset.skills_grid
            )
        if "fractions" in preset.experiments:
            variants = (("bc", 1), ("mdn", 10), ("latentfb", 20))
            runs.setdefault("fractions", []).extend(
                Run(head, c, f, seed) for f in preset.fractions for head, c in variants
            )
        if "ablation" in preset.experiments:
            runs.setdefault("ablation", []).extend(Run(h, 20, 1.0, seed) for h in ("mdn", "mdn_fb", "latentfb"))
    return runs


def mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))


def aggregate(runs: list[Run], per_run: dict[str, dict[str, Any]], key) -> dict[Any, dict[str, Any]]:
    """Group runs by `key(run)` and give mean ± std over training seeds of success@0 and AUC."""
    groups: dict[Any, list[Run]] = {}
    for run in runs:
        groups.setdefault(key(run), []).append(run)
    table = {}
    for group, members in groups.items():
        res = [per_run[r.name] for r in members]
        table[group] = {
            "success0": mean_std([r["success"][0] for r in res]),
            "auc": mean_std([r["auc"] for r in res]),
            "curve": np.mean([r["success"] for r in res], axis=0).tolist(),
            "n_models": len(members),
        }
    return table


def run_benchmark(
    preset_name: str,
    output_dir: Path,
    work_dir: Path,
    command: str,
    preset: Preset | None = None,
    launcher: str = "local",
) -> dict[str, Any]:
    """Everything: collect, train, evaluate, aggregate; writes results.json into `output_dir`. `launcher`: where
    the train and evaluate jobs run (`pipeline.run_jobs`: a local process pool, or Ray)."""
    preset = preset or PRESETS[preset_name]
    start = started()
    root = open_cache(work_dir, preset.protocol)
    data = collect_both(root, preset.protocol)
    experiments = plan(preset)
    unique = sorted({r for runs in experiments.values() for r in runs}, key=lambda r: r.name)
    models = list({r.arm.model.with_seed(r.seed) for r in unique})
    train_all(models, preset.protocol, data, root, preset.workers, "training models", launcher)
    train_seconds = time.time() - start["start"]
    arms = list({r.arm.label: r.arm for r in unique}.values())
    evaluated = evaluate_all(arms, preset.noise_scales, root, EVAL_SEED, preset.n_eval_episodes, data["clean"][0],
                             True, preset.seeds, preset.workers, "robustness sweeps", launcher)  # fmt: skip
    per_run = {r.name: evaluated[r.arm.label][r.seed]["policies"][f"{r.arm.label}_s{r.seed}"] for r in unique}
    expert = evaluated["expert"][0]
    label = {"skills": lambda r: (r.head, r.n_skills), "fractions": lambda r: (r.head, r.fraction),
             "ablation": lambda r: r.head, "demo": lambda r: r.head}  # fmt: skip
    tables = {exp: aggregate(runs, per_run, label[exp]) for exp, runs in experiments.items()}
    training = {r.name: training_summary(root / "train" / r.arm.model.with_seed(r.seed).name) for r in unique}
    result = {
        "preset": preset_name, "preset_config": asdict(preset), **provenance(command, start),
        "n_train_episodes": data["dart"][1], "train_seconds": train_seconds,
        "noise_scales": list(preset.noise_scales), "episode_seeds": expert["episode_seeds"],
        "head_defaults": {h: HEAD_DEFAULTS[h] for h in sorted({r.head for r in unique})},
        "runs": {r.name: {**asdict(r), "arm": r.arm.label, **{k: per_run[r.name][k] for k in RUN_KEYS},
                          **{k: v for k, v in training[r.name].items() if k != "curve"}} for r in unique},
        "expert": {k: expert["policies"]["expert"][k] for k in RUN_KEYS}, "noise_reference": expert["noise_reference"],
        "tables": {exp: {_key(k): v for k, v in t.items()} for exp, t in tables.items()},
    }  # fmt: skip
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "results.json").write_text(json.dumps(result, indent=2))
    return result


RUN_KEYS = ("success", "ci_low", "ci_high", "auc", "episode_success")


def _key(group: Any) -> str:
    return "/".join(str(g) for g in group) if isinstance(group, tuple) else str(group)
