#!/usr/bin/env bash
# RIB scenes against Aqsis 1.8.4 (docs/rib.md, issue 15 acceptance 1): every scene
# of ../shared/data/rib/ (uteapot, quadrics, patchmesh, gumbo_scene — the teapot and
# Gumbo are not bundled: their licences are not stated) rendered by each hider and
# compared with ../shared/data/reference/aqsis/ by ../shared/peers/compare.py.
# Usage: bench/rib.sh [HIDERS]   (default "reyes scanline"; release build)
# Prints one line per scene and hider: PSNR (dB), RMSE, differing pixels, seconds.
#        [BASE_BIN=binary] bench/rib.sh speed [RUNS]   (default 5)
# Speed against Aqsis (acceptance 3): uteapot_4096.rib (4096², PixelSamples 4 4,
# ShadingRate 1) by the Reyes hider on one thread; medians of CPU (user + system)
# and wall seconds and of peak RSS, and the micropolygon counts of --stats. Aqsis
# 1.8.4 took 58.1 s on one core, 7.7 M micropolygons, 134 MB (shared data README).
# With BASE_BIN, that binary too, in interleaved rounds, and the median per-round ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=../shared
cargo build --release -q
BIN=target/release/scanrender
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
if [ "${1:-}" = speed ]; then
  RUNS=${2:-5}
  # A copy, so that a rebuild during the run cannot change the binary under test.
  cp "$BIN" "$OUT/new"
  BINS="new"
  # BASE_BIN=path: also time that binary (a build of the base revision), in
  # interleaved rounds (base, new, base, new, …) so both see the same machine load.
  if [ -n "${BASE_BIN:-}" ]; then
    cp "$BASE_BIN" "$OUT/base"
    BINS="base new"
  fi
  R="render $SHARED/data/rib/uteapot_4096.rib -o $OUT/u.png --hider reyes --threads 1 --quiet"
  for b in $BINS; do : >"$OUT/cpu-$b"; : >"$OUT/wall-$b"; : >"$OUT/rss-$b"; done
  for _ in $(seq "$RUNS"); do
    for b in $BINS; do
      /usr/bin/time -f '%e %U %S %M' "$OUT/$b" $R 2>&1 | tail -1 |
        awk -v o="$OUT" -v b="$b" '{print $1 >> (o "/wall-" b); print $2 + $3 >> (o "/cpu-" b); print $4 / 1024 >> (o "/rss-" b)}'
    done
  done
  for b in $BINS; do
    cpu=$(median <"$OUT/cpu-$b")
    echo "$b: cpu $cpu s, wall $(median <"$OUT/wall-$b") s, peak RSS $(median <"$OUT/rss-$b") MB (median of $RUNS)"
    echo "$b: ratio to Aqsis (58.1 s): $(echo "scale=3; $cpu / 58.1" | bc)"
  done
  if [ -n "${BASE_BIN:-}" ]; then
    echo "new / base CPU, median of per-round ratios: $(paste "$OUT/cpu-new" "$OUT/cpu-base" | awk '{print $1 / $2}' | median)"
  fi
  "$OUT/new" $R --stats 2>&1 | grep -E 'upolys (created|shaded)|points shaded|sample tests'
  exit 0
fi
HIDERS=${1:-reyes scanline}
printf '%-12s %-9s %8s %8s %9s %6s\n' scene hider psnr_db rmse differing s
for s in uteapot quadrics patchmesh gumbo_scene; do
  for h in $HIDERS; do
    t0=$(date +%s.%N)
    $BIN render "$SHARED/data/rib/$s.rib" -o "$OUT/$s-$h.png" --hider "$h" --quiet
    t1=$(date +%s.%N)
    python3 "$SHARED/peers/compare.py" "$OUT/$s-$h.png" "$SHARED/data/reference/aqsis/$s.png" |
      awk -v s="$s" -v h="$h" -v t="$(echo "$t1 - $t0" | bc)" \
        '{printf "%-12s %-9s %8s %8s %9s %6.2f\n", s, h, $2, $4, $10, t}'
  done
done
