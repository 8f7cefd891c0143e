#!/usr/bin/env bash
# Reyes hider benchmarks (docs/benchmarks.md, "Reyes hider").
# Usage: bench/reyes.sh [RUNS]   (default 5; release build; run from the repo root)
# Whole-process wall times, medians of RUNS back-to-back rounds; prints markdown.
set -euo pipefail
cd "$(dirname "$0")/.."
# Peer scripts live beside the checkout (../shared/peers), never at a machine path.
PEERS=${PEERS:-$(cd .. && pwd)/shared/peers}
RUNS=${1:-5}
cargo build --release -q
BIN=target/release/scanrender
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
SCENE=scenes/teapot-patches.toml
now() { date +%s.%N; }
t() { local a b; a=$(now); "$@" >/dev/null 2>&1; b=$(now); echo "$b - $a" | bc -l; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
TP="render $SCENE --width 2048 --height 1536 --samples 16 --shading-rate 1 -q"
: >"$OUT/r2"; : >"$OUT/r1"; : >"$OUT/s2"; : >"$OUT/pov"
for i in $(seq "$RUNS"); do
  t $BIN $TP --hider reyes --threads 2 -o "$OUT/r2.png" >>"$OUT/r2"
  t $BIN $TP --hider reyes --threads 1 -o "$OUT/r1.png" >>"$OUT/r1"
  t $BIN $TP --hider scanline --threads 2 -o "$OUT/s2.png" >>"$OUT/s2"
  t python3 "$PEERS"/pov_teapot.py scenes/data/teapot 2048 1536 3 "$OUT/pov.png" >>"$OUT/pov"
done
R2=$(median <"$OUT/r2"); R1=$(median <"$OUT/r1"); S2=$(median <"$OUT/s2"); P=$(median <"$OUT/pov")
echo "### Speed: teapot 2048×1536, shading rate 1, 16 samples, whole process, medians of $RUNS rounds"
echo
echo "| run | median (s) |"
echo "|---|---|"
echo "| POV-Ray 3.7 (pov_teapot.py, AA depth 3, ≤ 16 samples, 2 threads) | $P |"
echo "| scanrender reyes, 2 threads | $R2 |"
echo "| scanrender reyes, 1 thread | $R1 |"
echo "| scanrender scanline, 2 threads | $S2 |"
echo
printf 'reyes / POV-Ray = %.2f×; reyes / scanline = %.2f×; 1 thread / 2 threads = %.2f×\n\n' \
  "$(echo "$R2/$P" | bc -l)" "$(echo "$R2/$S2" | bc -l)" "$(echo "$R1/$R2" | bc -l)"
$BIN $TP --hider reyes --threads 1 --stats -o "$OUT/r1.png" 2>"$OUT/st.txt"
UP=$(awk '/upolys shaded/ {print $3}' "$OUT/st.txt")
echo "Micropolygons diced + shaded + sampled (1 thread, \`--stats\` of one more run): $UP;"
printf 'per second per core over the whole process (median 1-thread time): %.0f\n\n' "$(echo "$UP/$R1" | bc -l)"
echo '```'
grep -E "^  (hide|shade|filter|write|total|split) " "$OUT/st.txt"
grep -E "upolys|grids|prims|samples  " "$OUT/st.txt"
echo '```'
echo

echo "### Time and error vs shading rate and samples: teapot 800×600, 2 threads"
echo "Error: RMSE (and PSNR) vs a 256-sample, shading-rate-0.25 reyes render (16-bit PNG, peers/compare.py); one run each."
echo
Q="render $SCENE --hider reyes --bit-depth 16 -q"
$BIN $Q --samples 256 --shading-rate 0.25 -o "$OUT/gt.png"
echo "| shading rate | samples | time (s) | RMSE | PSNR (dB) |"
echo "|---|---|---|---|---|"
for sr in 4 1 0.25; do
  for n in 4 16 64; do
    tt=$(t $BIN $Q --samples $n --shading-rate $sr -o "$OUT/e.png")
    c=$(python3 "$PEERS"/compare.py "$OUT/gt.png" "$OUT/e.png")
    e=$(echo "$c" | sed 's/.*rmse \([0-9.e-]*\).*/\1/')
    p=$(echo "$c" | sed 's/.*psnr_db \([0-9.inf-]*\).*/\1/')
    printf '| %s | %s | %.2f | %s | %s |\n' "$sr" "$n" "$tt" "$e" "$p"
  done
done
