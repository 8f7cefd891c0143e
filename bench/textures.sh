#!/usr/bin/env bash
# Texture filters (docs/benchmarks.md, "Texture filters"; Foley Fig. 17.12 with numbers):
# scenes/textured-plane.toml with each filter at 1 and 4 samples per pixel against a
# 1024-sample point-sampled reference (every sample shaded), PSNR over the plane and its
# far and near halves, whole-process time (median of RUNS); the images side by side in
# docs/images/texture-filters.png; then the speed line (docs/benchmarks.md, "Texture
# speed"): the plane at 2048², 4 spp, trilinear, against the same pattern from the
# procedural checker node, in interleaved rounds, medians of wall and CPU (user + sys)
# time, and lookups per second per core.
# Usage: bench/textures.sh [speed] [RUNS]   (default 3; run from the repo root;
#        `speed`: the speed line alone, without the slow 1024-sample reference)
set -euo pipefail
SPEED_ONLY=0
if [ "${1:-}" = speed ]; then SPEED_ONLY=1; shift; fi
RUNS=${1:-3}
cargo build --release -q
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
cp target/release/scanrender "$OUT/bin"
BIN="$OUT/bin"
now() { date +%s.%N; }
t() { local a b; a=$(now); "$@" >/dev/null 2>&1; b=$(now); echo "$b - $a" | bc -l; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
# A copy of the scene with absolute data paths and the filter (or a procedural checker).
variant() { # filter out.toml
  python3 - "$1" "$2" <<'EOF'
import os, sys
f, out = sys.argv[1], sys.argv[2]
s = open("scenes/textured-plane.toml").read()
s = s.replace('"data/', '"' + os.getcwd() + '/scenes/data/')
if f == "procedural":
    s = s.replace(
        'c   = { type = "texture", file = "' + os.getcwd() + '/scenes/data/checker-1024.png", filter = "trilinear" }',
        'odd = { type = "checker", frequency = 16 }\nc   = { type = "mix", a = [1, 1, 1], b = [0, 0, 0], t = "odd" }')
    assert "checker\", frequency" in s
else:
    s = s.replace('filter = "trilinear" }', 'filter = "%s" }' % f)
open(out, "w").write(s)
EOF
}
if [ "$SPEED_ONLY" = 0 ]; then
variant point "$OUT/ref.toml"
"$BIN" render "$OUT/ref.toml" --samples 1024 --shading-rate 0.25 -q -o "$OUT/ref.png"
echo "### Texture filters: scenes/textured-plane.toml (512×256), every sample shaded, against 1024 point samples per pixel"
echo
echo "| samples | filter | PSNR plane (dB) | far half | near half | time (s) |"
echo "|---:|---|---:|---:|---:|---:|"
for spp in 1 4; do
  for f in point bilinear trilinear sat ewa; do
    variant "$f" "$OUT/$f.toml"
    : >"$OUT/times"
    for i in $(seq "$RUNS"); do
      # --shading-rate 0.5: every sample shaded (the scan-line hider shades once per
      # pixel at rates >= 1), so "4 samples" are 4 lookups per pixel.
      t "$BIN" render "$OUT/$f.toml" --samples "$spp" --shading-rate 0.5 -q -o "$OUT/$f-$spp.png" >>"$OUT/times"
    done
    tm=$(median <"$OUT/times")
    read -r all far near < <(python3 - "$OUT/ref.png" "$OUT/$f-$spp.png" <<'EOF'
import sys
import numpy as np
from PIL import Image
# 8-bit PNGs (PIL reads 16-bit RGB PNGs as 8-bit): quantisation adds noise at
# about -59 dB, far below the filters' errors.
a = np.asarray(Image.open(sys.argv[1])).astype(np.float64) / 255.0
b = np.asarray(Image.open(sys.argv[2])).astype(np.float64) / 255.0
sky = np.array([0.3, 0.4, 0.6]) ** (1 / 2.2)
# Rows of the plane: from the first row that is not all sky (the horizon) down.
rows = [y for y in range(a.shape[0]) if np.abs(a[y, :, :3] - a[0, 0, :3]).max() > 0.02]
top, h = rows[0], a.shape[0]
mid = (top + h) // 2
def psnr(y0, y1):
    mse = ((a[y0:y1, :, :3] - b[y0:y1, :, :3]) ** 2).mean()
    return 10 * np.log10(1 / mse) if mse > 0 else float("inf")
print("%.2f %.2f %.2f" % (psnr(top, h), psnr(top, mid), psnr(mid, h)))
EOF
)
    printf '| %s | %s | %s | %s | %s | %.3f |\n' "$spp" "$f" "$all" "$far" "$near" "$tm"
  done
done
echo
python3 - "$OUT" docs/images/texture-filters.png <<'EOF'
import sys
from PIL import Image, ImageDraw
d, out = sys.argv[1], sys.argv[2]
names = ["ref", "point-1", "bilinear-1", "trilinear-1", "sat-1", "ewa-1"]
ims = [Image.open("%s/%s.png" % (d, n)).convert("RGB") for n in names]
w, h = ims[0].size
sheet = Image.new("RGB", (2 * w, 3 * h), "white")
for k, (n, im) in enumerate(zip(names, ims)):
    x, y = (k % 2) * w, (k // 2) * h
    sheet.paste(im, (x, y))
    label = "reference (1024 point samples)" if n == "ref" else n.replace("-1", ", 1 sample")
    ImageDraw.Draw(sheet).text((x + 6, y + 4), label, fill=(255, 255, 255))
sheet.save(out)
EOF
echo "(images: docs/images/texture-filters.png)"
echo
fi
# Speed: 2048², 4 spp, trilinear against the procedural checker, and throughput.
variant trilinear "$OUT/tri.toml"
variant procedural "$OUT/proc.toml"
read -r T P TC PC < <(python3 - "$BIN" "$OUT" "$RUNS" <<'EOF'
import os, statistics, subprocess, sys, time
# Interleaved rounds (texture, procedural, texture, ...) so that both see the same
# machine load; CPU time of the child (user + sys) beside its wall time.
bin, out, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
res = {"tri": ([], []), "proc": ([], [])}
for _ in range(runs):
    for s in ("tri", "proc"):
        t0 = time.perf_counter()
        p = subprocess.Popen([bin, "render", f"{out}/{s}.toml", "--width", "2048", "--height", "2048",
                              "--samples", "4", "-q", "-o", f"{out}/{s}.png"], stdout=subprocess.DEVNULL)
        _, status, ru = os.wait4(p.pid, 0)
        if status != 0:
            sys.exit(f"render of {s} failed")
        res[s][0].append(time.perf_counter() - t0)
        res[s][1].append(ru.ru_utime + ru.ru_stime)
m = statistics.median
print(m(res["tri"][0]), m(res["proc"][0]), m(res["tri"][1]), m(res["proc"][1]))
EOF
)
# Throughput: one thread's shading time (--stats), median of RUNS runs.
: >"$OUT/shade"
for i in $(seq "$RUNS"); do
  st=$("$BIN" render "$OUT/tri.toml" --width 2048 --height 2048 --samples 4 -q --threads 1 --stats -o "$OUT/t1.png" 2>&1)
  echo "$st" | awk '$1 == "shade" {print $2}' >>"$OUT/shade"
done
lookups=$(echo "$st" | awk '/^textures/ {gsub(/[()]/, ""); print $5}')
shade=$(median <"$OUT/shade")
echo "### Texture speed: the plane at 2048², 4 samples, 2 threads, whole process, medians of $RUNS interleaved rounds"
echo
echo "| surface | wall (s) | CPU, user + sys (s) |"
echo "|---|---:|---:|"
printf '| 1024² image texture, trilinear | %.3f | %.3f |\n| procedural checker node | %.3f | %.3f |\n' "$T" "$TC" "$P" "$PC"
printf '\ntexture / procedural = %.2f× wall, %.2f× CPU; %s lookups in %.3f s of one thread'"'"'s shading = %.1f M lookups / s / core\n' \
  "$(echo "$T/$P" | bc -l)" "$(echo "$TC/$PC" | bc -l)" "$lookups" "$shade" "$(echo "$lookups / $shade / 1000000" | bc -l)"
