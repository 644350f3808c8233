#!/usr/bin/env bash
# Seed 001 Tables I-V on the bounce5 world at the paper's counts (200 cycles per terrain and
# gait). Not part of `make demo` (the camera world takes minutes to record and track):
#   demo/bounce5_tables.sh            # REPEATS=50 as the seed; REPEATS=10 for a quick look
# Every number comes from `terrainctl train --repeat` / `energy`; demo/tables.py gathers the
# model cards into the seed's layout.
set -euo pipefail
T=${TERRAINCTL:-.venv/bin/terrainctl}
PY=${PYTHON:-.venv/bin/python}
B=${DEMO_OUT:-demo-out}/bounce5-paper
REPEATS=${REPEATS:-50}
CV=${CV:-stratified}   # the seed's random splits; CV=grouped holds whole runs out

[ -f "$B/captures/recordings.parquet" ] || {
  $T synth-dataset -o "$B/logs" --preset bounce5 --scale paper >/dev/null
  $T ingest "$B/logs" -o "$B/captures" >/dev/null
}
for space in raw fft_all fft_seg; do
  mkdir -p "$B/$space"
  printf '[bounce]\nspace = "%s"\n' "$space" > "$B/$space/features.toml"
  $T features "$B/captures" -o "$B/$space" --extractor bounce --config "$B/$space/features.toml" \
    --jobs 2 >/dev/null
  for model in mlp-10 mlp-15 lda qda logistic svm-poly svm-rbf svm-sigmoid; do
    # SVMs at their default C / gamma (a 110-point grid per split and space is hours here)
    grid=$(case $model in svm-*) echo "--grid none";; esac)
    $T train "$B/$space/bounce.parquet" -o "$B/$space/$model.skops" --model "$model" --cv "$CV" \
      --repeat "$REPEATS" $grid >/dev/null
  done
done
$PY demo/tables.py bounce "$B"
echo
echo "== seed 001 Table IV: 5 terrains vs 10 terrain x gait classes, rated per terrain (fft_seg)"
for model in qda hmm-meta; do
  $T train "$B/fft_seg/bounce.parquet" -o "$B/fft_seg/$model-5.skops" --model "$model" --cv "$CV" \
    --repeat "$REPEATS" --repeat-cycles 3 >/dev/null
  $T train "$B/fft_seg/bounce.parquet" -o "$B/fft_seg/$model-10.skops" --model "$model" --cv "$CV" \
    --repeat "$REPEATS" --repeat-cycles 3 --label-with gait --captures "$B/captures" >/dev/null
done
$PY demo/tables.py bounce-iv "$B/fft_seg"
echo
echo "== seed 001 Table V: energy over three gait cycles and J/cm (Eqs. 7-8)"
$T energy "$B/captures" -o "$B/energy.parquet" --gait-cycles 3
