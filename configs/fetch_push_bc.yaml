# lerobot-train --config_path=configs/fetch_push_bc.yaml  (override any key with --<key>=...)
# FetchPush, paper §IV-D / Appendix B: Adam lr 1e-4, batch 32, S=16; head "bc" with C=20 skills.
policy:
  type: latentfb
  head: bc
  n_skills: 20
  latent_dim: 16
  hidden_dims: [256, 256]
  n_latent_samples: 1  # the shipped default (a step 1.85× mdn_fb's, not 7×; benchmarks/latency.md)
  optimizer_lr: 1.0e-4
  # The paper's ELBO weights and Algorithm 1 (sampled z, argmax skill, mean action), pinned: the shipped head
  # defaults differ where the FetchPush study found better (configuration_latentfb.HEAD_DEFAULTS).
  recon_weight: 1.0
  kl_z_weight: 1.0
  sample_latent: true
  sample_action: false
  skill_persistence: 0.0
  device: cpu
  push_to_hub: false
dataset:
  repo_id: local/fetch_push
  root: outputs/data/fetch_push  # written by: latentfb-collect --root=outputs/data/fetch_push
output_dir: outputs/train/fetch_push_bc
batch_size: 32
steps: 20000
save_freq: 5000
log_freq: 500
num_workers: 0
seed: 1000
wandb:
  enable: false
