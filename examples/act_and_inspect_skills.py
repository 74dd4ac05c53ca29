"""Load a saved latentfb policy, act on raw observations, and inspect the skills of a batch.

python examples/act_and_inspect_skills.py --policy outputs/examples/policy --root <dataset> --repo_id <id>
"""

import argparse
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

from lerobot_latentfb.modeling_latentfb import LatentFBPolicy

parser = argparse.ArgumentParser()
parser.add_argument("--policy", type=Path, required=True)
parser.add_argument("--root", type=Path, required=True)
parser.add_argument("--repo_id", default="local/switching")
args = parser.parse_args()

policy = LatentFBPolicy.from_pretrained(args.policy)
preprocess, postprocess = make_pre_post_processors(policy.config, pretrained_path=str(args.policy))

# Act: raw observation in, raw action out; the skill and latent of the step are kept on the policy.
policy.reset()
observation = {"observation.state": torch.tensor([-0.5, -0.5])}
action = postprocess(policy.select_action(preprocess(observation)))
print(f"action {action.tolist()}  skill {policy.last_skill.tolist()}  z {policy.last_latent.squeeze().tolist()}")

# Inspect: for one episode, the switcher's prior p(δ|z), the posterior q(δ|z,u) and the chosen skill.
dataset = LeRobotDataset(args.repo_id, root=args.root, episodes=[0])
batch = preprocess(next(iter(torch.utils.data.DataLoader(dataset, batch_size=len(dataset)))))
skills = policy.infer_skills(batch)
print("skill per step (posterior argmax):", skills.skill.tolist())
print("skills used:", sorted(set(skills.skill.tolist())))

# Each skill's latent goal g_c and gain K_c (for mdn: read off its linear mean layer with eq. 2).
goals, gains = policy.goals_and_gains()
for c in sorted(set(skills.skill.tolist())):
    print(f"skill {c}: goal {goals[c].detach().numpy().round(2)}  |K| {gains[c].norm().item():.2f}")
