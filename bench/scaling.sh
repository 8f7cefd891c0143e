#!/usr/bin/env bash
# The scaling acceptance points (issue 16, acceptance 4; docs/benchmarks.md "Scaling"):
#   time   teapot pre-split into 32 and 32 768 patches, 1024×768, 16 spp, scan-line
#          and Reyes: whole-process wall and CPU (user+sys) time, medians of ROUNDS
#          interleaved rounds, and the median of the per-round 32 768 / 32 ratios;
#   memory the bunny subdivided to 5.6 M triangles at 4096², 1 spp, in each hider:
#          peak RSS (the render's own VmHWM from --stats) less its geometry bytes.
# Usage: bench/scaling.sh [time|memory|all] [ROUNDS]   (default: all 5; repo root)
# BASE_BIN=path: also run that binary in every round (same data, same order).
# MEM_HIDERS="scanline reference reyes" (default) picks the memory hiders.
# The data comes from `scanrender bench --set scaling --curve patches,triangles`
# (target/bench-cache/gen), made once if missing: the bench's own generator.
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-all}
ROUNDS=${2:-5}
cargo build --release -q
BIN=$PWD/target/release/scanrender
GEN=$PWD/target/bench-cache/gen
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
if [ ! -f "$GEN/teapot-split5.toml" ] || [ ! -f "$GEN/bunny-sub9.obj" ]; then
  echo "generating the data (scanrender bench --set scaling --curve patches,triangles)…" >&2
  "$BIN" bench --set scaling --curve patches,triangles --repeats 1 --out "$OUT/bench" >/dev/null
fi
bins=("$BIN")
[ -n "${BASE_BIN:-}" ] && bins+=("$BASE_BIN")
name() { [ "$1" = "$BIN" ] && echo this || echo base; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
# One render: prints "wall cpu peak_bytes geometry_bytes".
one() {
  local bin=$1 scene=$2 hider=$3 size=$4 spp=$5
  /usr/bin/time -f 'TIME %e %U %S' -o "$OUT/time" "$bin" render "$scene" --hider "$hider" \
    --width "${size%x*}" --height "${size#*x}" --samples "$spp" --threads 0 --stats --quiet \
    -o "$OUT/o.png" 2>"$OUT/stats"
  local peak geo
  peak=$(awk '/peak resident bytes/ {print $4}' "$OUT/stats")
  geo=$(awk '/geometry bytes/ {print $3}' "$OUT/stats")
  awk -v p="$peak" -v g="$geo" '/^TIME/ {printf "%s %.3f %s %s\n", $2, $3 + $4, p, g}' "$OUT/time"
}

if [ "$what" = time ] || [ "$what" = all ]; then
  echo "### Patches at fixed coverage: teapot 1024×768, 16 spp, whole process, $ROUNDS interleaved rounds"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  for r in $(seq "$ROUNDS"); do
    for bin in "${bins[@]}"; do
      for hider in scanline reyes; do
        for l in 0 5; do
          read -r wall cpu _ _ < <(one "$bin" "$GEN/teapot-split$l.toml" "$hider" 1024x768 16)
          echo "$wall" >>"$OUT/$(name "$bin")-$hider-$l.wall"
          echo "$cpu" >>"$OUT/$(name "$bin")-$hider-$l.cpu"
        done
      done
    done
  done
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo
  echo "| binary | hider | 32 patches wall (s) | 32 768 wall (s) | ratio (per-round median) | 32 CPU (s) | 32 768 CPU (s) | CPU ratio |"
  echo "|---|---|---:|---:|---:|---:|---:|---:|"
  for bin in "${bins[@]}"; do
    n=$(name "$bin")
    for hider in scanline reyes; do
      f="$OUT/$n-$hider"
      ratio() { paste "$f-5.$1" "$f-0.$1" | awk '{print $1/$2}' | median; }
      printf '| %s | %s | %s | %s | %.2f | %s | %s | %.2f |\n' "$n" "$hider" \
        "$(median <"$f-0.wall")" "$(median <"$f-5.wall")" "$(ratio wall)" \
        "$(median <"$f-0.cpu")" "$(median <"$f-5.cpu")" "$(ratio cpu)"
    done
  done
  echo
fi

if [ "$what" = memory ] || [ "$what" = all ]; then
  echo "### 5.6 M triangles at 4096², 1 spp: peak RSS (VmHWM) above geometry, one run each"
  echo
  echo "| binary | hider | triangles | wall (s) | CPU (s) | peak (MB) | geometry (MB) | above geometry (MB) |"
  echo "|---|---|---:|---:|---:|---:|---:|---:|"
  for bin in "${bins[@]}"; do
    for hider in ${MEM_HIDERS:-scanline reference reyes}; do
      read -r wall cpu peak geo < <(one "$bin" "$GEN/bunny-sub9.toml" "$hider" 4096x4096 1)
      tris=$(awk '/^  triangles  / {print $2}' "$OUT/stats")
      awk -v n="$(name "$bin")" -v h="$hider" -v t="$tris" -v w="$wall" -v c="$cpu" -v p="$peak" -v g="$geo" \
        'BEGIN {printf "| %s | %s | %s | %s | %s | %.1f | %.1f | %.1f |\n", n, h, t, w, c, p/1e6, g/1e6, (p-g)/1e6}'
    done
  done
fi
