#!/usr/bin/env bash
# The probe study of results/probes/README.md, in the order it was run (84 px first).
# One torch thread under nice on a shared 2-core machine. Every probe folder resumes: a
# finished probe is kept, so adding --probes trainable to a folder later runs only that.
set -u
cd "$(dirname "$0")/../.."
OUT=${OUT:-runs/probes}
CELLS=${CELLS:-runs/cpu-turns-zr-paper/cells}
P="nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/geopeg probe --threads 1 --cache $OUT/cache"
SCENES="--split scenes --num-test 4000"

probe() {  # name, flags...
  local name=$1; shift
  echo "== $name: $*"
  $P --out "$OUT/$name" "$@" >> "$OUT/$name.log" 2>&1 || echo "!! $name failed (see $OUT/$name.log)"
  tail -n 12 "$OUT/$name.log"
}
run_probe() {  # policy
  local run="$CELLS/$1__resnet18-slim__ZR__100/run"
  if [ -f "$run/checkpoints/last/model.safetensors" ]; then
    probe "run-$1" --run "$run" --probes run $SCENES
  else
    echo "!! no trained run $run yet"
  fi
}

mkdir -p "$OUT"
probe zr84-all --probes frozen trainable --steps 500 $SCENES
run_probe bc-mlp
run_probe diffusion
for v in top left_wrist right_wrist; do probe "zr84-$v" --views $v --probes frozen $SCENES; done
probe zr84-all-seeds --probes frozen
probe zr128-all --image-size 128 --probes frozen $SCENES
for v in top left_wrist right_wrist; do
  probe "zr128-$v" --image-size 128 --views $v --probes frozen $SCENES
done
probe zr224-all --image-size 224 --probes frozen $SCENES
for enc in imagenet-resnet50 imagenet-vit-b16 clip-resnet50 clip-vit-b16 mae-vit-b16 r3m-resnet50; do
  probe "pretrained-$enc" --encoder $enc --image-size 224 --probes frozen $SCENES
done
run_probe act
probe zr224-top --image-size 224 --views top --probes frozen $SCENES
# The frozen probe of zr84-all again: its first run predates the composed-turn column.
rm -f "$OUT/zr84-all/probes/frozen.json"
probe zr84-all --probes frozen trainable --steps 500 $SCENES
# Two of the lead's ZR attribution runs (BC-MLP with an auxiliary turn loss; top view only).
A=${A:-runs/attribution}
probe run-bc-mlp-turnaux --run "$A/zr-turnaux/cells/bc-mlp__resnet18-slim__ZR__100/run" \
  --probes run $SCENES
probe run-bc-mlp-top --run "$A/zr-top/cells/bc-mlp__resnet18-slim__ZR__100/run" \
  --probes run $SCENES
# Later, on the quiet machine: the wrist views alone at 224 px, zr84-all's trainable probe
# again (for the composed-turn column), the trainable probe of each view alone at 84 px.
for v in left_wrist right_wrist; do
  probe "zr224-$v" --image-size 224 --views $v --probes frozen $SCENES
done
rm -f "$OUT/zr84-all/probes/trainable.json"
probe zr84-all --probes frozen trainable --steps 500 $SCENES
for v in top left_wrist right_wrist; do
  probe "zr84-$v" --views $v --probes frozen trainable --steps 500 $SCENES
done
# The trainable probe of the top view without the random shift.
probe zr84-top-noshift --views top --probes trainable --steps 500 --shift-pad 0 $SCENES
