"""Build a latentfb policy from a LeRobotDataset's metadata, train it a few steps, and save it.

    python examples/train_from_dataset.py --out outputs/examples/policy [--root <dataset> --repo_id <id>]

Without --root it first writes a small dataset of the known 2-D switching system (datasets/).
"""

import argparse
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.feature_utils import dataset_to_policy_features

from lerobot_latentfb import LatentFBConfig
from lerobot_latentfb.datasets import switching_system, writer
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors

parser = argparse.ArgumentParser()
parser.add_argument("--out", type=Path, required=True)
parser.add_argument("--root", type=Path, default=None)
parser.add_argument("--repo_id", default="local/switching")
parser.add_argument("--steps", type=int, default=200)
parser.add_argument("--head", default="latentfb")
args = parser.parse_args()

root = args.root
if root is None:
    root = args.out.parent / "switching_dataset"
    writer.write_episodes(root, args.repo_id, fps=10, episodes=switching_system.episodes(30))
dataset = LeRobotDataset(args.repo_id, root=root)

# 1. The policy's features come from the dataset's metadata; the action is the output.
features = dataset_to_policy_features(dataset.meta.features)
config = LatentFBConfig(
    head=args.head, n_skills=4, latent_dim=4, device="cpu",
    input_features={k: f for k, f in features.items() if k.startswith("observation.")},
    output_features={"action": features["action"]},
)  # fmt: skip
policy = LatentFBPolicy(config)
preprocess, postprocess = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)

# 2. A few optimizer steps on normalised batches (lerobot-train does the same at scale).
loader = torch.utils.data.DataLoader(dataset, batch_size=64, shuffle=True)
optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
step = 0
while step < args.steps:
    for batch in loader:
        loss, info = policy.forward(preprocess(batch))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        if step % 50 == 0 or step == args.steps:
            print(f"step {step}: " + ", ".join(f"{k}={v:.3f}" for k, v in info.items()))
        if step == args.steps:
            break

# 3. Save policy and processors side by side, as a lerobot-train checkpoint does.
policy.save_pretrained(args.out)
preprocess.save_pretrained(args.out)
postprocess.save_pretrained(args.out)
print(f"saved to {args.out}")
