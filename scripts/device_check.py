"""One line for `scripts/device_check.sh`: a checkpoint's actions on DEVICE vs on the CPU, on the same dataset frames.

    python scripts/device_check.py CKPT DATASET_ROOT REPO_ID DEVICE TOL NAME

The policy runs Algorithm 1's deterministic execution (mean z, argmax skill, mean action) on both devices, so the
difference is the kernels' alone; it passes when the largest |Δaction| (env units) is ≤ TOL.
"""

import sys

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.evaluation.loading import load_policy

N_FRAMES = 64


def actions(ckpt: str, batch: dict, device: str) -> torch.Tensor:
    loaded = load_policy("device_check", ckpt, None, device)
    config = loaded.policy.config
    config.sample_latent, config.sample_action, config.skill_persistence = False, False, 0.0
    with torch.inference_mode():
        loaded.policy.reset()
        action = loaded.policy.select_action(loaded.preprocessor(dict(batch)))
        return loaded.postprocessor(action).float().cpu()


def main(ckpt: str, root: str, repo_id: str, device: str, tol: str, name: str) -> None:
    torch.manual_seed(0)
    dataset = LeRobotDataset(repo_id, root=root)
    frames = next(iter(torch.utils.data.DataLoader(dataset, batch_size=N_FRAMES, shuffle=True)))
    batch = {k: v for k, v in frames.items() if k.startswith("observation.") or k == "task"}
    here, cpu = actions(ckpt, batch, device), actions(ckpt, batch, "cpu")
    worst = (here - cpu).abs().max().item()
    verdict = "PASS" if worst <= float(tol) else "FAIL"
    print(f"{verdict}: actions {name} on {device} vs cpu, {len(cpu)} frames: max |Δ| {worst:.2e} (tolerance {tol})")


if __name__ == "__main__":
    main(*sys.argv[1:])
