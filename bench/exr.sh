#!/usr/bin/env bash
# EXR vs PNG output time (docs/benchmarks.md, "EXR output"; issue 17 acceptance 4).
# Usage: bench/exr.sh [RUNS] [SIZE]   (defaults 5 and 8192; release build; 2 threads)
# The bunny at SIZE², 1 sample per pixel: per round, one PNG render and one EXR
# render with each compression, back to back (whole process). Prints the medians of
# wall and CPU (user + system) time, the file sizes, size × time, and the median of
# the per-round EXR/PNG wall ratios (a round's runs are back to back, so a slow spell
# of the machine weighs on both sides of a ratio). On a loaded machine the wall
# ratio tends to the CPU ratio. Needs /usr/bin/time (Debian package `time`).
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-5}
SIZE=${2:-8192}
COMPRESSIONS=${COMPRESSIONS:-rle none zips zip piz}
cargo build --release -q
BIN=target/release/scanrender
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
# "wall cpu" of one run; the output is the last argument.
t() { /usr/bin/time -f '%e %U %S' "$@" 2>&1 >/dev/null | tail -1 | awk '{print $1, $2 + $3}'; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
R="render scenes/bunny.toml --width $SIZE --height $SIZE --samples 1 --threads 2 --quiet"
: >"$OUT/png.t"; : >"$OUT/png.c"
for c in $COMPRESSIONS; do : >"$OUT/$c.t"; : >"$OUT/$c.c"; : >"$OUT/$c.r"; done
# Each run writes a new file: the previous round's output is removed before the
# clock starts, since freeing a 376 MB file (its blocks and cached pages, ~0.08 s
# here, paid by the rename that replaces it) is not the render's work.
for _ in $(seq "$RUNS"); do
  rm -f "$OUT/b.png"
  read -r p pc < <(t $BIN $R -o "$OUT/b.png")
  echo "$p" >>"$OUT/png.t"; echo "$pc" >>"$OUT/png.c"
  for c in $COMPRESSIONS; do
    rm -f "$OUT/b-$c.exr"
    read -r e ec < <(t $BIN $R --exr-compression "$c" -o "$OUT/b-$c.exr")
    echo "$e" >>"$OUT/$c.t"; echo "$ec" >>"$OUT/$c.c"
    echo "$e / $p" | bc -l >>"$OUT/$c.r"
  done
done
size() { stat -c %s "$1"; }
png_t=$(median <"$OUT/png.t")
echo "### bunny ${SIZE}², 1 spp, 2 threads: medians of $RUNS rounds"
echo
echo "| output | median wall (s) | median CPU (s) | file (MB) | size × wall (MB·s) | median EXR/PNG wall ratio |"
echo "|---|---:|---:|---:|---:|---:|"
printf '| PNG 8-bit | %.2f | %.2f | %.1f | %.0f | |\n' "$png_t" "$(median <"$OUT/png.c")" \
  "$(echo "$(size "$OUT/b.png")/1000000" | bc -l)" "$(echo "$(size "$OUT/b.png")/1000000*$png_t" | bc -l)"
for c in $COMPRESSIONS; do
  ct=$(median <"$OUT/$c.t")
  mb=$(echo "$(size "$OUT/b-$c.exr")/1000000" | bc -l)
  printf '| EXR float, %s | %.2f | %.2f | %.1f | %.0f | %.2f |\n' "$c" "$ct" "$(median <"$OUT/$c.c")" "$mb" \
    "$(echo "$mb*$ct" | bc -l)" "$(median <"$OUT/$c.r")"
done
