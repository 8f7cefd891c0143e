#!/usr/bin/env bash
# RIB scenes against Aqsis 1.8.4 (docs/rib.md, issue 15 acceptance 1): every scene
# of ../shared/data/rib/ (uteapot, quadrics, patchmesh, gumbo_scene — the teapot and
# Gumbo are not bundled: their licences are not stated) rendered by each hider and
# compared with ../shared/data/reference/aqsis/ by ../shared/peers/compare.py.
# Usage: bench/rib.sh [HIDERS]   (default "reyes scanline"; release build)
# Prints one line per scene and hider: PSNR (dB), RMSE, differing pixels, seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
HIDERS=${1:-reyes scanline}
SHARED=../shared
cargo build --release -q
BIN=target/release/scanrender
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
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
