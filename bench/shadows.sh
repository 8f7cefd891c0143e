#!/usr/bin/env bash
# Shadow maps: time vs error (docs/shadows.md, "Time vs error"; issue 14 acceptance 2).
# scenes/shadow-sphere.toml (320×240, 16 samples) with the spot light's depth map at
# 256…4096 texels a side × 1…64 percentage-closer samples, against the ray-traced
# render (`shadows = "raytraced"`): PSNR over the image (8-bit sRGB PNG) and over the
# ray-traced shadow and its 2-pixel edge band (where the two differ at all), whole-process
# time (median of RUNS), the map's build time from --stats; then the ray-traced and
# unshadowed times. HIDER picks the hider (default scanline); RATE=0.25 shades every
# sample (the scan-line hider shades once per pixel and triangle at the default rate 1,
# so a ray-traced shadow edge is then as aliased as a point-sampled map's).
# Usage: bench/shadows.sh [RUNS]   (default 3; run from the repo root)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-3}
HIDER=${HIDER:-scanline}
RATE=${RATE:-1}
cargo build --release -q
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
cp target/release/scanrender "$OUT/bin"
BIN="$OUT/bin"
now() { date +%s.%N; }
t() { local a b; a=$(now); "$@" >/dev/null 2>&1; b=$(now); echo "$b - $a" | bc -l; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
# A copy of the scene with absolute data paths and the light's shadow keys replaced.
variant() { # out.toml shadows-value [resolution samples]
  python3 - "$@" <<'PY'
import os, sys
out, value = sys.argv[1], sys.argv[2]
s = open("scenes/shadow-sphere.toml").read()
s = s.replace('"data/', '"' + os.getcwd() + '/scenes/data/')
keys = "shadows = %s\n" % value
if len(sys.argv) > 3:
    keys += "shadow_resolution = %s\nshadow_samples = %s\n" % (sys.argv[3], sys.argv[4])
assert "\nshadows = true\n" in s
s = s.replace("\nshadows = true\n", "\n" + keys)
open(out, "w").write(s)
PY
}
run() { # toml png -> appends the median time to stdout
  : >"$OUT/times"
  for i in $(seq "$RUNS"); do
    t "$BIN" render "$1" --hider "$HIDER" --shading-rate "$RATE" -q -o "$2" >>"$OUT/times"
  done
  median <"$OUT/times"
}
variant "$OUT/ray.toml" '"raytraced"'
variant "$OUT/none.toml" false
TRAY=$(run "$OUT/ray.toml" "$OUT/ray.png")
TNONE=$(run "$OUT/none.toml" "$OUT/none.png")
psnr() { # a.png b.png -> "whole shadow"
  python3 - "$OUT/ray.png" "$1" "$OUT/none.png" <<'PY'
import sys
import numpy as np
from PIL import Image
ld = lambda p: np.asarray(Image.open(p).convert("RGB")).astype(np.float64) / 255.0
ray, img, none = (ld(p) for p in sys.argv[1:4])
# The ray-traced shadow (darker than unshadowed by more than 2/255), grown by 2 pixels.
sh = (none - ray).max(axis=2) > 2 / 255
grown = sh.copy()
for dy in range(-2, 3):
    for dx in range(-2, 3):
        grown |= np.roll(np.roll(sh, dy, 0), dx, 1)
def p(mask):
    mse = ((ray - img) ** 2)[mask].mean()
    return "%.2f" % (10 * np.log10(1 / mse)) if mse > 0 else "inf"
print(p(np.ones(sh.shape, bool)), p(grown))
PY
}
echo "### Shadow maps vs ray-traced: scenes/shadow-sphere.toml, 320×240, 16 spp, $HIDER hider, shading rate $RATE, medians of $RUNS runs"
echo
echo "| resolution | PCF samples | PSNR image (dB) | PSNR shadow + 2 px (dB) | time (s) | map build (s) |"
echo "|---:|---:|---:|---:|---:|---:|"
for res in 256 512 1024 2048 4096; do
  for n in 1 4 16 64; do
    variant "$OUT/m.toml" true "$res" "$n"
    tm=$(run "$OUT/m.toml" "$OUT/m.png")
    read -r all shadow < <(psnr "$OUT/m.png")
    tb=$("$BIN" render "$OUT/m.toml" --hider "$HIDER" --shading-rate "$RATE" -q --stats -o "$OUT/s.png" 2>&1 \
      | awk '/shadow maps/ {print $(NF-1)}')
    printf '| %s | %s | %s | %s | %.3f | %s |\n' "$res" "$n" "$all" "$shadow" "$tm" "$tb"
  done
done
echo
printf 'ray-traced: %.3f s; unshadowed: %.3f s (same scene, same settings)\n' "$TRAY" "$TNONE"
