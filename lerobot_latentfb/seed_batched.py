"""Seed-batched training: K training seeds of one latentfb configuration in one process, as one vectorised ensemble.

Why: on 2 cores the training seed is what every verdict here is short of, and one small model per core leaves most of
each step to per-tensor overhead (Adam over ~20 small tensors, Python, many small element-wise ops). Stacking the K
members' weights (`torch.func.stack_module_state`) and vectorising the loss and its gradient over them (`torch.func.
vmap`) turns K small GEMMs into one batched GEMM and K Adams into one over K-times-larger tensors (Adam is element-wise,
so it is exactly K Adams); `benchmarks/throughput.py` measures what it gains.

Each member is trained as if alone with its seed (`training.train_in_memory`): its initial weights are built under
`torch.manual_seed(seed)`, and its batch indices and its ε for z = μ + σ ε come, in the same order, from its own
generator started from the global state that seed leaves after the model is built. Its own gradient clipping, its own
plateau (`training.PlateauWatch`) and its own kept weights; a member that has stopped leaves the stack (the live ones
are re-stacked with their Adam state), and each member is written as an ordinary checkpoint. Its log rows lack the
training-time `switch_miss` reading (`policy.switch_miss_warning`, lerobot-train's warning), which no weight reads.
The results agree with `train_in_memory` up to float summation order (batched vs single GEMMs):
`tests/test_seed_batched.py`.

What cannot be vectorised trains one seed at a time through `train_in_memory` (`why_not_batched` says why, in one line):
LeRobot's own policy types, cameras and task strings (their inputs are not one tensor per frame), k-means goals (a
data-dependent first step), skill pruning, the KL warm-up (step-counting buffers), the moving average of the weights and
learning-rate schedules. `benchmarks/jobs.train_all` groups its jobs into such runs.
"""

import logging
import time
from collections.abc import Callable
from pathlib import Path

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch import Tensor
from torch.func import functional_call, grad_and_value, stack_module_state, vmap
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.training import (
    Plateau,
    PlateauWatch,
    check_plateau,
    held_out_metrics,
    latentfb_setup,
    save,
    set_features,
    train_in_memory,
)

CLIP_EPS = 1e-6  # torch.nn.utils.clip_grad_norm_'s: coefficient max_norm / (norm + eps), at most 1


def why_not_batched(config: PreTrainedConfig) -> str | None:
    """None when `config` trains seed-batched, else why not (one line)."""
    if not isinstance(config, LatentFBConfig):
        return f"policy type {config.type!r} is LeRobot's own (only latentfb's loss is vectorised)"
    reasons = {
        "cameras (policy.image_keys)": bool(config.image_keys),
        "task conditioning (policy.task_encoder)": config.uses_task,
        "policy.goal_init=kmeans": config.has_skills and config.goal_init == "kmeans",
        "policy.skill_prune_mass > 0": config.skill_prune_mass > 0,
        "policy.kl_warmup_steps > 0": config.kl_warmup_steps > 0,
        "policy.ema_decay > 0": config.ema_decay > 0,
        "a learning-rate schedule (policy.lr_warmup_steps / lr_decay_steps)": config.get_scheduler_preset() is not None,
    }
    found = [name for name, present in reasons.items() if present]
    return f"{', '.join(found)} cannot be vectorised over seeds" if found else None


def member_loss(model: torch.nn.Module, params: dict, buffers: dict, batch: dict, noise: Tensor | None) -> tuple:
    """One member's mean loss, and (its per-sample loss, per-sample terms) as the auxiliary output."""
    per_sample, terms = functional_call(model, (params, buffers), (batch,), {"noise": noise})
    return per_sample.mean(), (per_sample, terms)


def clip_members(grads: dict[str, Tensor], max_norm: float) -> Tensor:
    """Each member's gradients scaled as `clip_grad_norm_` scales one model's (in place); returns the (K,) norms
    before clipping."""
    norms = torch.stack([g.flatten(1).pow(2).sum(1) for g in grads.values()]).sum(0).sqrt()
    coefficient = (max_norm / (norms + CLIP_EPS)).clamp(max=1.0)
    for g in grads.values():
        g.mul_(coefficient.view(-1, *[1] * (g.dim() - 1)))
    return norms


class Members:
    """The live members' stacked weights, buffers and Adam, and their generators."""

    def __init__(self, policies: list[LatentFBPolicy], generators: list[torch.Generator], config: LatentFBConfig):
        params, self.buffers = stack_module_state([p.model for p in policies])
        self.params = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
        self.generators, self.config = generators, config
        self.live = list(range(len(policies)))  # each stacked row's member index
        template = policies[0]
        names = {id(param): name for name, param in template.model.named_parameters()}
        self.groups = [([names[id(p)] for p in group["params"]], group["lr"]) for group in template.get_optim_params()]
        self.optimizer = self.build()

    def build(self) -> torch.optim.Optimizer:
        groups = [{"params": [self.params[n] for n in names], "lr": lr} for names, lr in self.groups]
        return self.config.get_optimizer_preset().build(groups)

    def member_state(self, row: int) -> dict[str, Tensor]:
        """The state dict (of `LatentFBPolicy`) of the member in stacked row `row`."""
        weights = {**self.params, **self.buffers}
        return {f"model.{name}": value[row].detach() for name, value in weights.items()}

    def drop(self, members: list[int]) -> None:
        """Take stopped `members` out of the stack; the others keep their weights and Adam state."""
        keep = [row for row, member in enumerate(self.live) if member not in members]
        index = torch.tensor(keep)
        old = {name: (param, self.optimizer.state.get(param, {})) for name, param in self.params.items()}
        self.params = {name: param.detach()[index].clone().requires_grad_(True) for name, (param, _) in old.items()}
        self.buffers = {name: value[index].clone() for name, value in self.buffers.items()}
        self.optimizer = self.build()
        rows = len(self.live)
        for name, (_, state) in old.items():  # the rows' moments; Adam's step count is one scalar for all
            self.optimizer.state[self.params[name]] = {
                k: v[index].clone() if v.dim() and v.shape[0] == rows else v.clone() for k, v in state.items()
            }
        self.live = [self.live[row] for row in keep]


def seed_batched(
    config: LatentFBConfig,
    dataset: LeRobotDataset,
    steps: int,
    batch_size: int,
    seeds: list[int],
    output_dirs: list[Path],
    progress: bool = True,
    val_dataset: LeRobotDataset | None = None,
    plateau: Plateau | None = None,
    keep_from_min_steps: bool = False,
    snapshot_every: int = 0,
    on_done: Callable[[int], None] | None = None,
) -> list[Path]:
    """Train `config` once per seed in `seeds`, as `train_in_memory(config, dataset, steps, batch_size, seed,
    output_dir, ...)` would, vectorised over the seeds; returns each member's `output_dir/pretrained_model`.

    A configuration `why_not_batched` refuses trains one seed at a time through `train_in_memory` (one log line says
    so). Each member is written as soon as it stops, then `on_done(its index)` runs (a killed run keeps the finished
    ones); its training_log.json's wall_seconds are the whole group's until then (the members share one process)."""
    if len(seeds) != len(output_dirs) or len(set(seeds)) != len(seeds):
        raise LatentFBError("seeds", "distinct seeds, one output_dir each", f"{len(seeds)} seeds {seeds}, "
                            f"{len(output_dirs)} output_dirs", "pass one output_dir per seed")  # fmt: skip
    kwargs = {"progress": progress, "val_dataset": val_dataset, "plateau": plateau,
              "keep_from_min_steps": keep_from_min_steps, "snapshot_every": snapshot_every}  # fmt: skip
    reason = why_not_batched(config)
    if reason is not None or len(seeds) == 1:
        if reason is not None:
            logging.info(f"seed_batched: one seed at a time ({reason})")
        outs = []
        for member, (seed, output_dir) in enumerate(zip(seeds, output_dirs, strict=True)):
            outs.append(train_in_memory(config, dataset, steps, batch_size, seed, output_dir, **kwargs))
            if on_done is not None:
                on_done(member)
        return outs
    started = time.perf_counter()
    set_features(config, dataset)
    policies, generators = [], []
    for seed in seeds:  # each member's initial weights and random stream, as train_in_memory's with that seed
        torch.manual_seed(seed)
        if not policies:  # the processors and frames once (building them draws no random numbers)
            policy, preprocess, postprocess, frames, val, _ = latentfb_setup(config, dataset, val_dataset)
        else:
            policy = LatentFBPolicy(config, dataset_meta=dataset.meta)  # as latentfb_setup builds it
        generator = torch.Generator()
        generator.set_state(torch.get_rng_state())
        policies.append(policy.train())
        generators.append(generator)
    check_plateau(plateau, val)
    frames = {k: v for k, v in frames.items() if k != "task"}  # the task strings: read only by task conditioning
    n = len(frames["action"])
    sample = {k: v[:2] for k, v in frames.items()}
    policies[0].check_batch(sample, need_action=True, history=config.window_steps > 1)  # once: the step skips them
    members = Members(policies, generators, config)
    model = policies[0].model
    leading = (batch_size, *model.features(sample)[1].shape[1:-1])  # h's (B,), or (B, W) for the PI window
    shape = model.head.noise_shape(leading) if config.has_skills else None
    in_dims = (0, 0, 0, 0 if shape is not None else None)
    step_fn = vmap(grad_and_value(lambda p, b, x, e: member_loss(model, p, b, x, e), has_aux=True), in_dims=in_dims)
    watches = [PlateauWatch(plateau, keep_from_min_steps) for _ in seeds]
    max_steps = plateau.max_steps if plateau else steps
    every = plateau.eval_every if plateau else max(1, steps // 10)
    clip = config.get_optimizer_preset().grad_clip_norm
    bar = tqdm(range(1, max_steps + 1), desc=f"train {config.head} × {len(seeds)} seeds", disable=not progress)
    for step in bar:
        idx, noise = [], []
        for member in members.live:  # the order train_in_memory draws them in: indices, then the loss's ε
            g = generators[member]
            idx.append(torch.randint(0, n, (batch_size,), generator=g))
            if shape is not None:
                noise.append(torch.randn(shape, generator=g))
        index = torch.stack(idx)
        batch = {k: v[index] for k, v in frames.items()}
        with torch.no_grad():  # torch.func.grad still differentiates inside; no outer graph chains the steps
            grads, (loss, (per_sample, terms)) = step_fn(members.params, members.buffers, batch,
                                                         torch.stack(noise) if noise else None)  # fmt: skip
        finite = torch.isfinite(loss)
        if not finite.all():  # before any update: the first bad member's error, as train_in_memory raises it
            row = int((~finite).nonzero()[0])
            policy = policies[members.live[row]]
            policy.training_forwards = step
            policy.non_finite_loss({k: v[row] for k, v in batch.items()}, {k: v[row] for k, v in terms.items()},
                                    per_sample[row])  # fmt: skip
        norms = clip_members(grads, clip)
        for name, param in members.params.items():
            param.grad = grads[name]
        members.optimizer.step()
        if snapshot_every and step % snapshot_every == 0:
            for row, member in enumerate(members.live):
                policies[member].load_state_dict(members.member_state(row))
                save(policies[member], preprocess, postprocess, output_dirs[member] / "snapshots" / f"step_{step}")
        if step % every and step != max_steps:
            continue
        stopped = []
        last = step == max_steps
        for row, member in enumerate(members.live):
            policy = policies[member]
            policy.load_state_dict(members.member_state(row))
            info = {k: v[row].mean().item() for k, v in terms.items()}
            entry = {"step": step, "loss": loss[row].item(), "grad_norm": norms[row].item(), **info,
                     **(held_out_metrics(policy, val) if val else {})}  # fmt: skip
            if watches[member].record(entry, policy.state_dict) or last:
                stopped.append(member)
                settings = {"batch_size": batch_size, "seed": seeds[member], "frames": n,
                            "episodes": dataset.num_episodes, "wall_seconds": time.perf_counter() - started,
                            "seed_batched": len(seeds)}  # fmt: skip
                watches[member].finish(policy, preprocess, postprocess, output_dirs[member], settings)
                if on_done is not None:
                    on_done(member)
        if len(stopped) == len(members.live):
            break
        if stopped:
            members.drop(stopped)
    bar.close()
    return [output_dir / "pretrained_model" for output_dir in output_dirs]
