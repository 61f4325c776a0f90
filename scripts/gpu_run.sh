#!/usr/bin/env bash
# One run on a CUDA machine: benchmark the MJX backends at 4096 and 16384 environments against the
# CPU backend, then continue the official recipe's training there for TRAIN_S seconds (SIGTERM saves
# the checkpoint) and leave the checkpoint and progress.csv under OUT, for the CPU backend to evaluate.
#
#   bash scripts/gpu_wheels.sh      # on a machine with the package index: wheels into .gpu-wheels/
#   OUT=/path TRAIN_S=300 bash scripts/gpu_run.sh    # on the GPU machine (PyTorch and JAX with CUDA there)
#
# Settings (environment): OUT (required), DEVICE (cuda), BACKENDS ("mjx-jax mjx-warp"; one that
# cannot be imported is skipped), BENCH_ENVS ("4096 16384"), TRAIN_BACKEND (mjx-jax), TRAIN_ENVS
# (4096, the recipe's batch), TRAIN_S (300), WHEELS (.gpu-wheels).
set -uo pipefail
cd "$(dirname "$0")/.."
: "${OUT:?set OUT to the folder for the results}"
DEVICE=${DEVICE:-cuda} BACKENDS=${BACKENDS:-"mjx-jax mjx-warp"} BENCH_ENVS=${BENCH_ENVS:-"4096 16384"}
TRAIN_BACKEND=${TRAIN_BACKEND:-mjx-jax} TRAIN_ENVS=${TRAIN_ENVS:-4096} TRAIN_S=${TRAIN_S:-300}
WHEELS=${WHEELS:-.gpu-wheels}
mkdir -p "$OUT"
log() { echo "[$(date +%T)] $*" | tee -a "$OUT/run.log"; }

if ! command -v gyf >/dev/null; then
  log "installing gyf from $WHEELS (no index)"
  # --no-deps: the machine's own torch, JAX and numpy stay; a package neither brings shows as an ImportError below.
  python -m pip install -q --no-index --no-deps "$WHEELS"/*.whl 2>&1 | tail -3 | tee -a "$OUT/run.log"
  python -m pip install -q --no-index --no-deps --no-build-isolation -e . 2>&1 | tail -3 | tee -a "$OUT/run.log"
fi
{ nvidia-smi --query-gpu=name,memory.total --format=csv,noheader; python -c "import torch, jax; print('torch', torch.__version__, torch.cuda.is_available(), 'jax', jax.__version__, jax.devices())"; } 2>&1 | tee "$OUT/device.txt"

for backend in $BACKENDS; do
  for envs in $BENCH_ENVS; do
    log "bench $backend $envs"
    gyf bench --backend "$backend" --device "$DEVICE" --envs "$envs" 2>&1 | tail -3 | tee "$OUT/bench_${backend}_${envs}.txt"
  done
done

log "train transition_code on $TRAIN_BACKEND, $TRAIN_ENVS environments, $TRAIN_S s"
resume=()
[ -f checkpoints/transition_code/model_latest.pt ] && resume=(--resume checkpoints/transition_code/model_latest.pt)
timeout -s TERM -k 120 "$TRAIN_S" gyf train transition_code "${resume[@]}" --backend "$TRAIN_BACKEND" \
  --device "$DEVICE" --task.env.sim.num-envs "$TRAIN_ENVS" --log-dir "$OUT/train" 2>&1 | tail -5 | tee -a "$OUT/run.log"
ls -la "$OUT/train" | tee -a "$OUT/run.log"
