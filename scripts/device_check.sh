#!/usr/bin/env bash
# The GPU check: every head trained by LeRobot's `lerobot-train --policy.device=cuda` (latentfb twice: state, and
# a camera + state + task policy), evaluated by `lerobot-eval` on the GPU, and its actions compared with the same
# checkpoint on the CPU. One line per check; the lines also go to benchmarks/device_check.md. Nothing depends on it:
# run it whenever a CUDA machine is at hand (about 5 minutes there).
#
#   bash scripts/device_check.sh               # DEVICE=cuda
#   DEVICE=cpu STEPS=20 bash scripts/device_check.sh   # the same plumbing on a machine without a GPU
#
# The comparison: the policy in Algorithm 1's deterministic execution (mean z, argmax skill, mean action) on 64
# dataset frames through the saved processors, once on DEVICE and once on the CPU; it passes when the largest
# |Δaction| (env units) is ≤ TOL (default 1e-3: float32 kernels differ across devices, cuDNN convolutions use TF32).
set -euo pipefail
cd "$(dirname "$0")/.."

DEVICE=${DEVICE:-cuda}
STEPS=${STEPS:-200}
TOL=${TOL:-1e-3}
BIN=${BIN:-.venv/bin}
WORK=${WORK:-outputs/device_check}
REPORT=${REPORT:-benchmarks/device_check.md}
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl
rm -rf "$WORK"
mkdir -p "$WORK"
LINES=()
check() { LINES+=("$1"); echo "$1"; }
# run LOG CMD...: CMD's output to $WORK/LOG.log; on failure its tail, a FAIL line and the end of the check.
run() { local log="$WORK/$1.log"; shift; "$@" >"$log" 2>&1 || { tail -30 "$log"; check "FAIL: $*"; exit 1; }; }
START=$(date +%s)

# Data: FetchPush state demos, and a 2-task MetaWorld camera dataset (LeRobot's 4 state dims + a 64² camera).
run collect_fetch_push "$BIN/latentfb-collect" --env.type=fetch_push --n_episodes=20 --root="$WORK/fetch_push" --progress=false
run collect_metaworld "$BIN/latentfb-collect" --env.type=metaworld_state --env.task=reach-v3,button-press-topdown-v3 \
  --env.image_size=64 --env.state=agent_pos --n_episodes=2 --root="$WORK/metaworld" --repo_id=local/metaworld \
  --progress=false

for name in latentfb mdn_fb mdn bc camera; do
  case $name in
    camera) head=latentfb; data=(--dataset.repo_id=local/metaworld --dataset.root="$WORK/metaworld")
            extra=(--policy.vision_backbone=small_cnn --policy.task_encoder=table)
            env=(--env.type=metaworld_state --env.task=reach-v3 --env.image_size=64 --env.state=agent_pos
                 --env.episode_length=50) ;;
    *) head=$name; data=(--dataset.repo_id=local/fetch_push --dataset.root="$WORK/fetch_push"); extra=()
       env=(--env.type=fetch_push) ;;
  esac
  t0=$(date +%s)
  run "train_$name" "$BIN/lerobot-train" --policy.type=latentfb --policy.head="$head" --policy.device="$DEVICE" "${extra[@]}" \
    "${data[@]}" --output_dir="$WORK/train_$name" --steps="$STEPS" --batch_size=64 --save_freq="$STEPS" \
    --log_freq=$(( STEPS / 4 > 0 ? STEPS / 4 : 1 )) --num_workers=0 --wandb.enable=false --policy.push_to_hub=false
  ckpt="$WORK/train_$name/checkpoints/last/pretrained_model"
  loss=$(grep -o "loss:[0-9.e+-]*" "$WORK/train_$name.log" | tail -1 || true)
  check "train $name ($head) on $DEVICE: $STEPS steps in $(( $(date +%s) - t0 )) s, last logged ${loss:-loss: none}"
  t0=$(date +%s)
  run "eval_$name" "$BIN/lerobot-eval" --policy.path="$ckpt" --policy.device="$DEVICE" "${env[@]}" --eval.n_episodes=2 \
    --eval.batch_size=2 --eval.use_async_envs=false --output_dir="$WORK/eval_$name"
  success=$("$BIN/python" -c "import json,sys; print(json.load(open(sys.argv[1]))['overall']['pc_success'])" \
    "$WORK/eval_$name/eval_info.json")
  check "eval $name on $DEVICE: 2 episodes, success $success %, $(( $(date +%s) - t0 )) s"
  check "$("$BIN/python" scripts/device_check.py "$ckpt" "${data[1]#--dataset.root=}" "${data[0]#--dataset.repo_id=}" \
    "$DEVICE" "$TOL" "$name" 2>"$WORK/compare_$name.log")"
done

check "total: $(( $(date +%s) - START )) s"
{
  echo "# Device check (\`bash scripts/device_check.sh\`, DEVICE=$DEVICE)"
  echo
  echo "- commit: $(git rev-parse --short HEAD)$(git status --porcelain -- lerobot_latentfb | grep -q . && echo ' (with uncommitted changes)'); $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "- machine: $(uname -n), $(nproc) CPUs, GPU $("$BIN/python" -c 'import torch; print(torch.cuda.get_device_name() if torch.cuda.is_available() else "none")'); $("$BIN/python" -c 'import torch, lerobot; print("torch", torch.__version__, "lerobot", lerobot.__version__)')"
  echo "- $STEPS training steps per policy at batch 64; actions compared on 64 dataset frames, tolerance $TOL (env units)"
  echo
  printf -- '- %s\n' "${LINES[@]}"
} >"$REPORT"
echo "wrote $REPORT"
