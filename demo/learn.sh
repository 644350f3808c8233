#!/usr/bin/env bash
# `make demo`, second half: train / evaluate / fuse on the simulated worlds, printing the
# analogues of seed 000 Tables 1-4 (walas12) and seed 002 Table 2 (hybrid5). Every number
# comes from the CLI; demo/tables.py only gathers the JSON the commands wrote.
set -euo pipefail
T=${TERRAINCTL:-.venv/bin/terrainctl}
PY=${PYTHON:-.venv/bin/python}
OUT=${DEMO_OUT:-demo-out}
W=$OUT/walas12-${WALAS12_SCALE:-paper}

# seed 000: the walas12 world at the paper's counts (42 steps, 84 patches per terrain)
# --jobs 2: the Kinect sessions render in two worker processes (same bytes)
$T synth-dataset -o "$W/logs" --preset walas12 --scale "${WALAS12_SCALE:-paper}" --jobs 2 >/dev/null
$T ingest "$W/logs" -o "$W/captures" >/dev/null
$T features "$W/captures" -o "$W/features" --jobs 2 \
  --extractor tactile-stats --extractor tactile-fft --extractor tactile-stats+fft \
  --extractor cloud-patch --extractor vision-hsv
mkdir -p "$W/reports"
for f in tactile-stats tactile-fft tactile-stats+fft cloud-patch vision-hsv; do
  $T train "$W/features/$f.parquet" -o "$W/models/$f.skops" --model svm-rbf --search full --cv split \
    --jobs 2 >/dev/null
  $T evaluate "$W/models/$f.skops" "$W/features/$f.parquet" --split test --json \
    -o "$W/probs/$f.parquet" --plot "$W/plots/confusion-$f.png" > "$W/reports/$f.json"
done
echo
$PY demo/tables.py table1 "$W/reports"
echo
echo "== seed 000 Tables 2-4 and §4.3: fusion of tactile (Fourier), depth and vision (test split)"
$T fuse "$W/probs/tactile-fft.parquet" "$W/probs/cloud-patch.parquet" "$W/probs/vision-hsv.parquet" \
  --align by-label --rule all --subsets --stage cloud-patch,vision-hsv --stage +tactile-fft \
  -o "$W/probs/fused.parquet" --plot "$W/plots/fusion-rules.png"
$T evaluate "$W/probs/fused.parquet" --plot "$W/plots/confusion-fused.png" | tail -n 2

# seed 002 Table 2: LDA vs linear SVM, filtered vs unfiltered depth, quadtree levels 2-5
H=$OUT/hybrid5
for level in 2 3 4 5; do
  for filter in true false; do
    d="$H/table2/L$level-$filter"
    mkdir -p "$d"
    printf '[depth-quadtree]\nlevel = %s\nfilter = %s\n' "$level" "$filter" > "$d/features.toml"
    $T features "$H/captures" -o "$d" --extractor depth-quadtree --config "$d/features.toml" >/dev/null
    for model in lda svm-linear; do
      # --jobs 1: on tables this small, starting worker processes costs more than it saves
      $T train "$d/depth-quadtree.parquet" -o "$d/$model.skops" --model "$model" --cv split \
        --jobs 1 >/dev/null
    done
  done
done
echo
echo "== seed 002 Table 2 on hybrid5 --scale small (64x48 binned sensor, 2 scans per class and split:"
echo "   far fewer and coarser frames than the paper; benchmarks/calibrate_hybrid5.py runs paper scale)"
$PY demo/tables.py table2 "$H/table2" --plot "$H/table2/table2.png"
echo "figures: $W/plots/*.png, $H/table2/table2.png"
