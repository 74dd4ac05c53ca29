"""FetchPush skill table (paper Table III direction) and latent stability, MDN(20) vs LatentFB(20).

    python benchmarks/skills/run.py [--demos 300] [--steps 8000]

Collects scripted-expert demos, trains both heads in memory (training.py) in two processes, then on
held-out demos segments every episode with each policy's skill posterior q(δ|z,u) and reports
skills used per episode, the paper's average skill duration and its stay fraction, the transition
fraction, and the per-skill closed-loop stability of a fitted linear latent model. Writes
benchmarks/skills/RESULTS.md and results.json; the numbers come only from this run.
"""

import argparse
import json
import multiprocessing as mp
import platform
import shlex
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb import LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.skill_report import skill_summary
from lerobot_latentfb.evaluation.stability_report import stability_summary
from lerobot_latentfb.training import train_in_memory

HERE = Path(__file__).parent
# The settings this benchmark's committed results were made with, pinned (the shipped head defaults changed
# after them): the earlier ELBO weights and 2 z-samples, and Algorithm 1's deterministic execution.
LATENTFB_TUNED = {"n_latent_samples": 2, "recon_weight": 0.1, "kl_z_weight": 0.1}
DETERMINISTIC = {"sample_latent": False, "sample_action": False, "skill_persistence": 0.0}
HEADS = {"MDN(20)": ("mdn", DETERMINISTIC), "LatentFB(20)": ("latentfb", {**LATENTFB_TUNED, **DETERMINISTIC})}


def train(head: str, overrides: dict, root: Path, n_train: int, steps: int, out: Path) -> Path:
    torch.set_num_threads(1)
    dataset = LeRobotDataset("local/fetch_push", root=root, episodes=list(range(n_train)))
    config = LatentFBConfig(head=head, n_skills=20, optimizer_lr=1e-3, device="cpu", **overrides)
    return train_in_memory(config, dataset, steps, 256, seed=0, output_dir=out, progress=False)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--demos", type=int, default=300)
    parser.add_argument("--held_out", type=int, default=50)
    parser.add_argument("--steps", type=int, default=8000)
    parser.add_argument("--work_dir", type=Path, default=Path("outputs/bench/skills"))
    args = parser.parse_args()
    start = time.time()
    root = args.work_dir / f"fetch_push_{args.demos + args.held_out}"
    if not (root / "meta" / "info.json").is_file():
        env_cfg = FetchPushEnvConfig()
        episodes = [e for e in collect_episodes(env_cfg, args.demos + args.held_out, seed=0) if e.success]
        write_dataset(episodes, env_cfg, "local/fetch_push", root)
    n_total = LeRobotDataset("local/fetch_push", root=root).num_episodes
    n_train = n_total - args.held_out
    with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as pool:
        jobs = {
            name: pool.submit(train, head, over, root, n_train, args.steps, args.work_dir / head)
            for name, (head, over) in HEADS.items()
        }
        ckpts = {name: job.result() for name, job in jobs.items()}

    held_out = LeRobotDataset("local/fetch_push", root=root, episodes=list(range(n_train, n_total)))
    results = {}
    for name, ckpt in ckpts.items():
        checkpoint = load_policy("skills", ckpt, None, "cpu", skills=True)
        episodes = encode_episodes(checkpoint, held_out, source="posterior", progress=False)
        goals, gains = (t.detach().numpy() for t in checkpoint.policy.goals_and_gains())
        summary = skill_summary(episodes, n_skills=20)
        stability = stability_summary(episodes, goals, gains)
        results[name] = {
            "skills_used": summary["per_episode_mean_std"]["skills_used"],
            "skill_duration": summary["per_episode_mean_std"]["skill_duration"],
            "stay_fraction": summary["per_episode_mean_std"]["stay_fraction"],
            "transition_fraction": summary["per_episode_mean_std"]["transition_fraction"],
            "skills_used_overall": len(summary["skills_used_overall"]),
            "n_skills_fitted": stability["n_skills_fitted"],
            "n_skills_stable": stability["n_skills_stable"],
            "stable_transition_fraction": stability["stable_transition_fraction"],
            "spectral_radii": [s["spectral_radius"] for s in stability["skills"]],
        }
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    command = shlex.join(["python", *sys.argv])
    meta = {"command": command, "commit": commit, "machine": f"{platform.node()}, {platform.platform()}, 2-core CPU",
            "wall_seconds": time.time() - start, "train_episodes": n_train, "held_out_episodes": n_total - n_train,
            "steps": args.steps}  # fmt: skip
    (HERE / "results.json").write_text(json.dumps({"meta": meta, "results": results}, indent=2))

    pm = lambda pair: f"{pair[0]:.3f} ± {pair[1]:.3f}"  # noqa: E731
    lines = [
        "# FetchPush skills and stability: MDN(20) vs LatentFB(20) (paper Table III direction)",
        "",
        f"- command: `{command}`; commit {commit}; machine: {meta['machine']}; wall time {meta['wall_seconds']:.0f} s",
        f"- {n_train} training demos, {args.steps} steps (batch 256, lr 1e-3, seed 0), latentfb overrides "
        f"{LATENTFB_TUNED}; statistics on {n_total - n_train} held-out demos, skills = argmax q(δ|z,u)",
        "- duration = the paper's average fraction of time steps spent consecutively in one skill (mean run "
        "length / T); stay fraction = 1 − transition fraction (what Table III's 'duration' column sums to 1 with)",
        "- stability: per-skill ridge fit z_{t+1} = A_c z_t + B_c u_t on encoder means; closed loop "
        "e_{t+1} = (A_c − B_c K_c) e_t is stable iff its spectral radius < 1 (discrete time)",
        "",
        "| model | skills used / episode | skill duration | stay fraction | transition fraction | skills used "
        "overall | stable skills (fitted) | stable transition share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {pm(r['skills_used'])} | {pm(r['skill_duration'])} | {pm(r['stay_fraction'])} | "
            f"{pm(r['transition_fraction'])} | {r['skills_used_overall']} | {r['n_skills_stable']} "
            f"({r['n_skills_fitted']}) | {r['stable_transition_fraction']:.2f} |"
        )
    lfb, mdn = results["LatentFB(20)"], results["MDN(20)"]
    more = lfb["skills_used"][0] > mdn["skills_used"][0]
    shorter = lfb["skill_duration"][0] < mdn["skill_duration"][0]
    lines += [
        "",
        "## Target (issue: LatentFB uses more skills per task and has shorter durations than MDN)",
        f"- more skills per episode: {lfb['skills_used'][0]:.2f} vs {mdn['skills_used'][0]:.2f} → "
        f"{'met' if more else 'NOT met'}",
        f"- shorter average skill duration: {lfb['skill_duration'][0]:.3f} vs {mdn['skill_duration'][0]:.3f} → "
        f"{'met' if shorter else 'NOT met'}",
        "",
    ]
    (HERE / "RESULTS.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
