#!/usr/bin/env bash
# scripts/train_network.sh on a GPU machine (one H100/H200, 16 cores) in one call: renders on
# 14 of the cores, then trains on the GPU in bfloat16 with a larger dataset, batch and crop.
#
#   scripts/train_network_gpu.sh [WORK_DIR]      (default runs/network-gpu)
#
# Resumable like scripts/train_network.sh; every variable of that script can still be set.
# To add data to what a shipped network learned, pass INIT=src/specdepth/nets/weights/<name>.safetensors
# and a SEED no earlier run used.
set -euo pipefail
export TRAIN_COUNT=${TRAIN_COUNT:-6000}
export VAL_COUNT=${VAL_COUNT:-200}
export TEST_COUNT=${TEST_COUNT:-200}
export HELDOUT_COUNT=${HELDOUT_COUNT:-100}
export GEN_WORKERS=${GEN_WORKERS:-14}
export DEVICE=${DEVICE:-cuda}
export BF16=${BF16:-1}
export BATCH=${BATCH:-32}
export RES=${RES:-256}
export EPOCHS=${EPOCHS:-30}
export TRAIN_ARGS=${TRAIN_ARGS:---workers 8}
exec "$(dirname "$0")/train_network.sh" "${1:-runs/network-gpu}"
