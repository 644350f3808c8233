#!/usr/bin/env bash
# `make demo`, last part: the gait-speed supervisor from the acceleration grid (seed 000 §5),
# a route replayed through the tactile classifier, and the hybrid robot's locomotion chart
# over its recorded route (seed 002 §4-6). Runs after demo/learn.sh (it reuses its models).
set -euo pipefail
T=${TERRAINCTL:-.venv/bin/terrainctl}
OUT=${DEMO_OUT:-demo-out}
W=$OUT/walas12-${WALAS12_SCALE:-paper}
G=$OUT/gait-grid-paper
H=$OUT/hybrid5

echo
echo "== seed 000 §5: acceleration grid (12 terrains x 2 lift x 7 lowering speeds) -> supervisor"
$T synth-dataset -o "$G/logs" --preset gait-grid --scale paper >/dev/null
$T ingest "$G/logs" -o "$G/captures" >/dev/null
$T features "$G/captures" -o "$G/features" --extractor accel-trial >/dev/null
$T synth-controller "$G/features/accel-trial.parquet" -o "$G/controller" --lift 0.8 --events grouped

echo
echo "== a route replayed: tactile (Fourier) decisions -> majority vote -> supervisor"
$T simulate --controller "$G/controller" --route demo/route.toml \
  --probs "$W/probs/tactile-fft.parquet" --window 3 --sweep-window 1..11 \
  --trials "$G/captures" -o "$G/timeline.parquet" --plot "$G/controller/sweep.png"

echo
echo "== seed 002: the hybrid robot's locomotion chart over its recorded route (small scale)"
$T synth-controller --chart hybrid5 -o "$H/chart" | tail -n 3
$T train "$H/features/depth-quadtree.parquet" -o "$H/models/svm-linear.skops" --model svm-linear \
  --cv split >/dev/null
$T simulate --controller "$H/chart" --model "$H/models/svm-linear.skops" \
  --features "$H/features/depth-quadtree.parquet" --captures "$H/captures" --window 3
echo "figures: $G/controller/*.png, $H/chart/chart.png"
