#!/usr/bin/env bash
# Peak resident memory of big renders vs a tiny one (the process + scene baseline).
# Usage: bench/memory.sh [SCENE] [SIZE] [HIDER] [RUNS] [FORMATS]
#   defaults: scenes/bunny.toml 16384, the scene's hider, 1 run, "png exr".
# With RUNS > 1 every render is repeated and the median peak RSS and wall time are
# printed (peak RSS varies by a few hundred KB from run to run with the thread
# timing). Needs /usr/bin/time (Debian package `time`) and a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-scenes/bunny.toml}
size=${2:-16384}
hider=${3:-}
runs=${4:-1}
formats=${5:-png exr}
extra=()
[ -n "$hider" ] && extra=(--hider "$hider")
cargo build --release -q
bin=target/release/scanrender
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
one() { /usr/bin/time -f '%M %e' "$bin" render "$scene" "${extra[@]}" --samples 1 --quiet "$@" 2>&1 >/dev/null | tail -1; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
# Median peak RSS (KB) and wall time (s) of RUNS renders.
rss() {
  : >"$out/kb"; : >"$out/s"
  for _ in $(seq "$runs"); do
    read -r kb s < <(one "$@")
    echo "$kb" >>"$out/kb"; echo "$s" >>"$out/s"
  done
  echo "$(median <"$out/kb") $(median <"$out/s")"
}
geo=$("$bin" render "$scene" "${extra[@]}" --width 8 --height 8 --samples 1 --stats -o "$out/g.png" 2>&1 | awk '/geometry bytes/ {print $3}')
read -r base_kb base_s < <(rss --width 64 --height 64 -o "$out/small.png")
echo "scene $scene, hider ${hider:-scene default}, geometry $((geo / 1024)) KiB, medians of $runs run(s)"
printf '%-26s %12s %10s\n' render "peak RSS MB" "wall s"
printf '%-26s %12.2f %10s\n' "64x64 png (baseline)" "$(echo "$base_kb/1024" | bc -l)" "$base_s"
for ext in $formats; do
  read -r kb s < <(rss --width "$size" --height "$size" -o "$out/big.$ext")
  printf '%-26s %12.2f %10s\n' "${size}x${size} $ext" "$(echo "$kb/1024" | bc -l)" "$s"
  rm -f "$out/big.$ext"
done
