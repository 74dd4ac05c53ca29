"""The FetchPush benchmarks' models, arms and cache, shared by every preset (demo, quick, full, study).

Everything lives in one cache root per *protocol* (demo count, DART noise, held-out split, batch, plateau
criterion): datasets, trained models, execution variants and evaluations, each written by a `jobs` job and reused
on rerun. Presets with the same protocol (quick and study) share their models instead of training them twice.
"""

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from lerobot_latentfb.benchmarks.jobs import TrainJob, collect_demos, robustness, run_jobs, train_all, variant
from lerobot_latentfb.configuration_latentfb import EXECUTION_KEYS, HEAD_DEFAULTS
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.training import Plateau

Settings = tuple[tuple[str, Any], ...]  # LatentFBConfig overrides, hashable
REPO_ID = "local/fetch_push"

# The point every model label is relative to: the settings of the study's starting point (the pre-study
# defaults, lr of the earlier quick preset). Pinned here, so a label names the same model whatever the shipped
# defaults (HEAD_DEFAULTS) become.
BASE = {"optimizer_lr": 1e-3, "n_skills": 20, "hidden_dims": (256, 256), "recon_weight": 1.0, "kl_z_weight": 1.0,
        "sample_latent": False, "sample_action": False, "skill_persistence": 0.0}  # fmt: skip
# latentfb's starting point: the ELBO weights of the earlier benchmark (recon 0.1, KL(z) 0.1), named options.
HEAD_BASE = {"latentfb": {"recon_weight": 0.1, "kl_z_weight": 0.1}}


def _text(value: Any) -> str:
    """A setting's value as a folder-name-safe string: (512, 512) → 512x512."""
    return "x".join(map(str, value)) if isinstance(value, tuple | list) else str(value)


def canonical(head: str, settings: dict[str, Any]) -> Settings:
    """Overrides in a fixed order, without those equal to the head's starting point (one label per config)."""
    base = {**BASE, **HEAD_BASE.get(head, {})}
    norm = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    return tuple(sorted((k, v) for k, v in norm.items() if base.get(k, object()) != v))


@dataclass(frozen=True)
class Model:
    """One trained model: head, data ('clean' | 'dart'), config overrides, data fraction, training seed."""

    head: str
    data: str
    settings: Settings = ()
    fraction: float = 1.0
    seed: int = 0

    @property
    def label(self) -> str:
        """The arm this model belongs to (every field but the seed)."""
        extra = "".join(f"_{k}={_text(v)}" for k, v in self.settings)
        frac = "" if self.fraction == 1.0 else f"_f{int(100 * self.fraction)}"
        return f"{self.head}_{self.data}{frac}{extra}"

    @property
    def name(self) -> str:
        return f"{self.label}_s{self.seed}"

    def with_seed(self, seed: int) -> "Model":
        return Model(self.head, self.data, self.settings, self.fraction, seed)


@dataclass(frozen=True)
class Arm:
    """What is evaluated: the models of one label, optionally with execution overrides (no retraining)."""

    model: Model  # its seed is ignored: every training seed asked for is evaluated
    execution: Settings = ()
    first_seed_only: bool = False  # trained and evaluated with the first training seed only (time budget)

    @property
    def label(self) -> str:
        return self.model.label + "".join(f"+{k}={_text(v)}" for k, v in self.execution)


def shipped(head: str, data: str = "dart", fraction: float = 1.0, **settings: Any) -> Arm:
    """The arm of a head at its shipped defaults (HEAD_DEFAULTS, chosen by the study), plus `settings`."""
    resolved = {**HEAD_DEFAULTS[head], **settings}
    train = {k: v for k, v in resolved.items() if k not in EXECUTION_KEYS}
    execution = {k: v for k, v in resolved.items() if k in EXECUTION_KEYS}
    return Arm(Model(head, data, canonical(head, train), fraction), canonical(head, execution))


def settings_for(model: Model) -> dict[str, Any]:
    """The LatentFBConfig fields of `model`: its label's origin (BASE, HEAD_BASE) plus its overrides."""
    return {"device": "cpu", "push_to_hub": False, **BASE, **HEAD_BASE.get(model.head, {}), **dict(model.settings)}


@dataclass(frozen=True)
class Protocol:
    """What makes two trained models comparable, and so what one cache root holds."""

    n_demos: int  # expert episodes attempted per dataset (seeds 0 … n_demos − 1); failures are dropped
    dart_noise: float  # DART execution-noise std of the 'dart' dataset (env action units)
    val_fraction: float  # last episodes of each dataset held out for the plateau criterion
    batch_size: int
    plateau: Plateau

    @property
    def id(self) -> str:
        return f"n{self.n_demos}_dart{self.dart_noise}"


def open_cache(work_dir: Path, protocol: Protocol) -> Path:
    """The cache root of `protocol` under `work_dir`; refuses a root made under another protocol."""
    root = work_dir / protocol.id
    root.mkdir(parents=True, exist_ok=True)
    saved, wanted = root / "protocol.json", json.loads(json.dumps(asdict(protocol)))
    if not saved.is_file():
        saved.write_text(json.dumps(wanted, indent=1))
    elif json.loads(saved.read_text()) != wanted:
        raise LatentFBError(str(saved), f"protocol {wanted}", json.loads(saved.read_text()),
                            "pass another --work_dir, or delete that folder to retrain")  # fmt: skip
    return root


def collect_both(root: Path, protocol: Protocol) -> dict[str, tuple[Path, int]]:
    """The clean and the DART dataset of a protocol: name → (root, number of episodes kept)."""
    data = root / "data"
    return {
        name: (path, collect_demos(FetchPushEnvConfig(), path, protocol.n_demos, REPO_ID, 0, noise))
        for name, path, noise in (("clean", data / "clean", 0.0),
                                  ("dart", data / f"dart{protocol.dart_noise}", protocol.dart_noise))
    }  # fmt: skip


def train_job(model: Model, protocol: Protocol, data_root: Path, n_episodes: int, out: Path,
              snapshot_every: int = 0) -> TrainJob:  # fmt: skip
    """One model to its held-out plateau: the first `fraction` of the episodes before the held-out last ones
    (`snapshot_every` > 0: its weights saved every that many steps too, `TrainJob.snapshot_every`)."""
    val_episodes = held_out_episodes(protocol, n_episodes)
    n_train = max(1, round(model.fraction * (n_episodes - len(val_episodes))))
    return TrainJob(model.head, settings_for(model), REPO_ID, data_root, out, model.seed, protocol.batch_size,
                    episodes=list(range(n_train)), plateau=protocol.plateau, val_episodes=val_episodes,
                    snapshot_every=snapshot_every)  # fmt: skip


def held_out_episodes(protocol: Protocol, n_episodes: int) -> list[int]:
    """The last `val_fraction` of a dataset's episodes (at least one): the held-out demos the plateau reads."""
    n_val = max(1, round(protocol.val_fraction * n_episodes))
    return list(range(n_episodes - n_val, n_episodes))


def train_models(models: list[Model], protocol: Protocol, data: dict[str, tuple[Path, int]], root: Path,
                 workers: int, desc: str, launcher: str = "local", snapshot_every: int = 0) -> None:  # fmt: skip
    """Train every model (kept ones are reused) into `root/train/<model name>`."""
    jobs = [train_job(m, protocol, *data[m.data], root / "train" / m.name, snapshot_every) for m in models]
    train_all(jobs, workers, launcher, desc)


def eval_cache(root: Path, seed: int, n_episodes: int, scales: tuple[float, ...], noise_kind: str = "gauss",
               trajectory_key: str | None = None) -> Path:  # fmt: skip
    """The folder of a root's robustness sweeps on one (noise kind, episode seeds, episode count, σ grid), and
    whether they keep each episode's `trajectory_key` observations (a folder of their own: large)."""
    kind = "" if noise_kind == "gauss" else f"{noise_kind}_"  # the gauss caches keep the names they had
    kept = f"_{trajectory_key}" if trajectory_key else ""
    return root / "eval" / f"{kind}{seed}_{n_episodes}x{'-'.join(map(str, scales))}{kept}"


def evaluate_all(arms: list[Arm], scales: tuple[float, ...], root: Path, seed: int, n_episodes: int,
                 reference: Path, expert: bool, seeds: tuple[int, ...], workers: int, desc: str,
                 launcher: str = "local", noise_kind: str = "gauss", trajectory_key: str | None = None,
                 ) -> dict[str, dict[int, dict[str, Any]]]:  # fmt: skip
    """Per arm label: {training seed: robustness result of that model}; plus 'expert' when asked. Cached per
    (noise kind, episode seeds, episode count, σ grid): the reference std is the root's clean data, one per root.
    `trajectory_key`: the sweeps also keep each episode's raw observation of that key."""
    runs: list[tuple[str, int, Path | None, str, str]] = []
    for arm in arms:
        for s in seeds:
            model = arm.model.with_seed(s)
            ckpt = variant(root / "train" / model.name / "pretrained_model", arm.execution,
                           root / "variants" / f"{arm.label}_s{s}" / "pretrained_model")  # fmt: skip
            runs.append((arm.label, s, ckpt, f"{arm.label}_s{s}", f"{arm.label}_s{s}"))
    if expert:
        runs.append(("expert", 0, None, "expert", "expert_s0"))
    cache = eval_cache(root, seed, n_episodes, scales, noise_kind, trajectory_key)
    return sweep_runs(runs, scales, seed, n_episodes, reference, cache, noise_kind, workers, desc, launcher,
                      trajectory_key)  # fmt: skip


def sweep_runs(runs: list[tuple[str, int, Path | None, str, str]], scales: tuple[float, ...], seed: int,
               n_episodes: int, reference: Path, cache: Path, noise_kind: str, workers: int, desc: str,
               launcher: str = "local", trajectory_key: str | None = None,
               ) -> dict[str, dict[int, dict[str, Any]]]:  # fmt: skip
    """One FetchPush sweep per run (key, training seed, checkpoint or None = the scripted expert, policy name, cache
    file stem), all on the same episodes and noise draws: {key: {training seed: result}}."""
    env = FetchPushEnvConfig(render_mode=None)
    calls = [([ckpt] if ckpt else [], [name] if ckpt else [], env, scales, seed, n_episodes, reference,
              cache / f"{stem}.json", ckpt is None, None, 0.0, trajectory_key, noise_kind)
             for _, _, ckpt, name, stem in runs]  # fmt: skip
    results: dict[str, dict[int, dict[str, Any]]] = {}
    for (key, s, *_), result in zip(runs, run_jobs(robustness, calls, workers, launcher, desc), strict=True):
        results.setdefault(key, {})[s] = result
    return results
