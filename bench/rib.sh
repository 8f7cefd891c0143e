#!/usr/bin/env bash
# RIB scenes against Aqsis 1.8.4 (docs/rib.md, issue 15 acceptance 1): every scene
# of ../shared/data/rib/ (uteapot, quadrics, patchmesh, gumbo_scene — the teapot and
# Gumbo are not bundled: their licences are not stated) rendered by each hider and
# compared with ../shared/data/reference/aqsis/ by ../shared/peers/compare.py.
# Usage: bench/rib.sh [HIDERS]   (default "reyes scanline"; release build)
# Prints one line per scene and hider: PSNR (dB), RMSE, differing pixels, seconds.
#        bench/rib.sh speed [RUNS]   (default 5)
# Speed against Aqsis (acceptance 3): uteapot_4096.rib (4096², PixelSamples 4 4,
# ShadingRate 1) by the Reyes hider on one thread; medians of CPU (user + system)
# and wall seconds and of peak RSS, and the micropolygon counts of --stats. Aqsis
# 1.8.4 took 58.1 s on one core, 7.7 M micropolygons, 134 MB (shared data README).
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
  R="render $SHARED/data/rib/uteapot_4096.rib -o $OUT/u.png --hider reyes --threads 1 --quiet"
  : >"$OUT/cpu"; : >"$OUT/wall"; : >"$OUT/rss"
  for _ in $(seq "$RUNS"); do
    /usr/bin/time -f '%e %U %S %M' $BIN $R 2>&1 | tail -1 |
      awk -v o="$OUT" '{print $1 >> (o "/wall"); print $2 + $3 >> (o "/cpu"); print $4 / 1024 >> (o "/rss")}'
  done
  cpu=$(median <"$OUT/cpu")
  echo "cpu $cpu s, wall $(median <"$OUT/wall") s, peak RSS $(median <"$OUT/rss") MB (median of $RUNS)"
  echo "ratio to Aqsis (58.1 s): $(echo "scale=3; $cpu / 58.1" | bc)"
  $BIN $R --stats 2>&1 | grep -E 'upolys (created|shaded)|points shaded'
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
