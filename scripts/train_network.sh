#!/usr/bin/env bash
# One command: generate the data, train the joint network, evaluate it, export it, and train its
# wrong-depth classifier (the learned removal's reliability).
#
#   scripts/train_network.sh [WORK_DIR]          (default runs/network)
#
# Resumable: run the same command again after an interruption. Finished samples are skipped by
# `generate`, training continues from its last checkpoint (`train --resume`; a larger EPOCHS
# continues a finished run), and evaluation, export and the classifier rerun only when the
# weights are newer than their outputs. Every setting is an
# environment variable (defaults: the 2-core CPU recipe of docs/nets/training.md, about 3 hours):
#
#   DATA=DIR            datasets (default WORK_DIR/data): train/, val/, test/, test_heldout/, classifier_train/
#   SEED=S              training-set seed; val S+900, test S+800, held-out shapes S+950, the classifier's
#                       scenes S+1000 (scenes the network does not learn on) (default 14000)
#   TRAIN_COUNT=N       training scenes (400); VAL_COUNT (60), TEST_COUNT (60), HELDOUT_COUNT (30),
#                       CLASSIFIER_COUNT (400)
#   CAMERA=PRESET       generator camera (d435_424x240); SENSOR=rules|stereo (rules)
#   GEN_WORKERS=K       render processes (2)
#   NAME=RUN            run folder name under WORK_DIR (joint)
#   ENCODER=E           smp encoder (tu-tf_efficientnet_lite0); PRETRAINED=1|0 (1: ImageNet weights)
#   INIT=WEIGHTS        start from these weights (train --init) instead of ImageNet / scratch
#   LAYOUT=rgb|rgbd     network input (rgb); HEADS=... (confidence,reliability,transparent; empty: none)
#   RES=S               training crop side in pixels (192); BATCH (8); EPOCHS (12); LR (default of train)
#   OBJECT_SHARE=F      share of the normal loss on object pixels (0.5); OBJECT_CROP_P=P (0.5)
#   DEVICE=cpu|cuda     (cpu); BF16=1 for bfloat16 autocast (GPUs, CPUs with AMX); THREADS=T (torch's default)
#   TRAIN_ARGS="..."    further `specdepth train joint` flags
#   CLEARGRASP=DIR      real ClearGrasp D435 frames to score as well (optional)
#   STEPS=...           which of generate,train,eval,export,classifier to run (all)
#   ONNX_ARGS="..."     `specdepth export-onnx` flags (--fp16: float16 weights, half the file)
#   SPECDEPTH=CMD       the specdepth command (specdepth)
#
# The GPU recipe (one H100, 16 cores) is scripts/train_network_gpu.sh: the same steps, more data.
set -euo pipefail

WORK=${1:-runs/network}
DATA=${DATA:-$WORK/data}
SEED=${SEED:-14000}
TRAIN_COUNT=${TRAIN_COUNT:-400}
VAL_COUNT=${VAL_COUNT:-60}
TEST_COUNT=${TEST_COUNT:-60}
HELDOUT_COUNT=${HELDOUT_COUNT:-30}
CLASSIFIER_COUNT=${CLASSIFIER_COUNT:-400}
CAMERA=${CAMERA:-d435_424x240}
SENSOR=${SENSOR:-rules}
GEN_WORKERS=${GEN_WORKERS:-2}
NAME=${NAME:-joint}
ENCODER=${ENCODER:-tu-tf_efficientnet_lite0}
PRETRAINED=${PRETRAINED:-1}
INIT=${INIT:-}
LAYOUT=${LAYOUT:-rgb}
HEADS=${HEADS-confidence,reliability,transparent}
RES=${RES:-192}
BATCH=${BATCH:-8}
EPOCHS=${EPOCHS:-12}
LR=${LR:-}
OBJECT_SHARE=${OBJECT_SHARE:-0.5}
OBJECT_CROP_P=${OBJECT_CROP_P:-0.5}
DEVICE=${DEVICE:-cpu}
BF16=${BF16:-0}
THREADS=${THREADS:-}
TRAIN_ARGS=${TRAIN_ARGS:-}
CLEARGRASP=${CLEARGRASP:-}
STEPS=${STEPS:-generate,train,eval,export,classifier}
SPECDEPTH=${SPECDEPTH:-specdepth}
ONNX_ARGS=${ONNX_ARGS---fp16}

RUN="$WORK/$NAME"
WEIGHTS="$RUN/joint-unet-$ENCODER.safetensors"
want() { [[ ",$STEPS," == *",$1,"* ]]; }
say() { printf '\n== %s: %s\n' "$(date -u +%H:%M:%S)" "$*"; }

if want generate; then
    common=(--camera "$CAMERA" --sensor "$SENSOR" --workers "$GEN_WORKERS")
    say "generating val ($VAL_COUNT), train ($TRAIN_COUNT), test ($TEST_COUNT), held-out shapes ($HELDOUT_COUNT) in $DATA"
    $SPECDEPTH generate -o "$DATA/val" --count "$VAL_COUNT" --seed $((SEED + 900)) "${common[@]}"
    $SPECDEPTH generate -o "$DATA/train" --count "$TRAIN_COUNT" --seed "$SEED" "${common[@]}"
    $SPECDEPTH generate -o "$DATA/test" --count "$TEST_COUNT" --seed $((SEED + 800)) "${common[@]}"
    $SPECDEPTH generate -o "$DATA/test_heldout" --count "$HELDOUT_COUNT" --seed $((SEED + 950)) --shapes heldout "${common[@]}"
    if want classifier; then
        $SPECDEPTH generate -o "$DATA/classifier_train" --count "$CLASSIFIER_COUNT" --seed $((SEED + 1000)) "${common[@]}"
    fi
fi

# train.done holds the epoch count of a finished run: a rerun with the same EPOCHS skips training
if want train && [[ "$(cat "$RUN/train.done" 2>/dev/null)" != "$EPOCHS" ]]; then
    if [[ -f "$RUN/checkpoint.json" ]]; then
        say "resuming $RUN"
        args=(--resume --epochs "$EPOCHS")
        [[ -n "$THREADS" ]] && args+=(--threads "$THREADS")
    else
        say "training $RUN"
        args=(--data "$DATA/train" --val "$DATA/val" --encoder "$ENCODER" --input-layout "$LAYOUT"
              --resolution "$RES" --batch "$BATCH" --epochs "$EPOCHS" --device "$DEVICE"
              --object-share "$OBJECT_SHARE" --object-crop-p "$OBJECT_CROP_P")
        [[ -n "$HEADS" ]] && args+=(--heads "$HEADS")
        [[ -n "$INIT" ]] && args+=(--init "$INIT")
        [[ -z "$INIT" && "$PRETRAINED" == 1 ]] && args+=(--pretrained)
        [[ -n "$LR" ]] && args+=(--lr "$LR")
        [[ "$BF16" == 1 ]] && args+=(--bf16)
        [[ -n "$THREADS" ]] && args+=(--threads "$THREADS")
    fi
    # shellcheck disable=SC2086  # TRAIN_ARGS is a list of flags
    $SPECDEPTH train joint -o "$RUN" "${args[@]}" $TRAIN_ARGS
    echo "$EPOCHS" > "$RUN/train.done"
fi

if want eval && [[ ! "$RUN/eval_heldout_shapes.json" -nt "$WEIGHTS" ]]; then
    say "evaluating $WEIGHTS on $DATA/test, $DATA/test_heldout${CLEARGRASP:+ and $CLEARGRASP}"
    threads=()
    [[ -n "$THREADS" ]] && threads=(--threads "$THREADS")
    real=()
    [[ -n "$CLEARGRASP" ]] && real=(--cleargrasp "$CLEARGRASP")
    $SPECDEPTH eval-nets --weights "$WEIGHTS" --data "$DATA/test" -o "$RUN/eval_heldout_seeds.json" \
        --examples "$RUN/examples_heldout_seeds.png" "${real[@]}" "${threads[@]}"
    # written last: its presence marks the evaluation as done
    $SPECDEPTH eval-nets --weights "$WEIGHTS" --data "$DATA/test_heldout" -o "$RUN/eval_heldout_shapes.json" \
        --examples "$RUN/examples_heldout_shapes.png" "${threads[@]}"
fi

if want export && [[ ! "${WEIGHTS%.safetensors}.onnx" -nt "$WEIGHTS" ]]; then
    say "exporting $WEIGHTS to ONNX"
    # shellcheck disable=SC2086  # ONNX_ARGS is a list of flags
    $SPECDEPTH export-onnx --weights "$WEIGHTS" $ONNX_ARGS
fi

ONNX="${WEIGHTS%.safetensors}.onnx"
CLASSIFIER="${WEIGHTS%.safetensors}.wrong-depth.onnx"
if want classifier && [[ ! "$CLASSIFIER" -nt "$ONNX" ]]; then
    say "training the wrong-depth classifier of $ONNX on $DATA/classifier_train"
    threads=()
    [[ -n "$THREADS" ]] && threads=(--threads "$THREADS")
    $SPECDEPTH train-classifier --data "$DATA/classifier_train" --val "$DATA/val" --network "$ONNX" \
        -o "$CLASSIFIER" "${threads[@]}"
fi
say "done: $WEIGHTS"
