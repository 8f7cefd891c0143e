#!/usr/bin/env bash
# Bicubic patches (issue 4): memory, flatness vs time, speed vs POV-Ray.
# Usage: bench/patches.sh [memory|flatness|pov|all] [ROUNDS]   (default: all 5)
#   memory    peak RSS of the teapot at 2048² and 16384² (MEM_SPP samples, default 1)
#   flatness  teapot-patches.toml 800×600 16 spp at flatness 2 … 0.1: quads, error, time
#   pov       teapot 2048×1536 16 spp vs POV-Ray bicubic_patch (AA depth 3), back to
#             back, ROUNDS rounds, medians and ratio
# Needs /usr/bin/time, python3, povray (for pov) and a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
# Peer scripts live beside the checkout (../shared/peers), never at a machine path.
PEERS=${PEERS:-$(cd .. && pwd)/shared/peers}
what=${1:-all}
rounds=${2:-5}
cargo build --release -q
bin=$PWD/target/release/scanrender
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

median() { sort -g | awk '{a[NR]=$1} END {if (NR % 2) print a[(NR+1)/2]; else print (a[NR/2]+a[NR/2+1])/2}'; }
wall() { /usr/bin/time -f '%e' "$@" 2>&1 >/dev/null | tail -1; }

if [ "$what" = memory ] || [ "$what" = all ]; then
  echo "## memory: scenes/teapot-patches.toml, peak RSS (/usr/bin/time %M)"
  printf '%-22s %12s %10s\n' render "peak RSS MB" "wall s"
  for spp in ${MEM_SPP:-1}; do
    for size in 2048 16384; do
      read -r kb s < <(/usr/bin/time -f '%M %e' "$bin" render scenes/teapot-patches.toml --hider scanline \
        --width "$size" --height "$size" --samples "$spp" --quiet -o "$out/m.png" 2>&1 >/dev/null | tail -1)
      printf '%-22s %12.1f %10s\n' "${size}² ${spp} spp png" "$(echo "$kb/1024" | bc -l)" "$s"
      rm -f "$out/m.png"
    done
  done
fi

if [ "$what" = flatness ] || [ "$what" = all ]; then
  echo "## flatness: scenes/teapot-patches.toml 800×600 16 spp, median of $rounds (whole process)"
  echo "quads and max errors: cargo test --release --test patches_flatness -- --nocapture"
  printf '%-10s %10s %10s\n' flatness quads "median s"
  for f in 2 1 0.5 0.25 0.1; do
    sed -e "s/^flatness = .*/flatness = $f/" -e "s|\"data/teapot\"|\"$PWD/scenes/data/teapot\"|" \
      scenes/teapot-patches.toml >"$out/f.toml"
    quads=$("$bin" render "$out/f.toml" --hider scanline --quiet --stats -o "$out/f.png" 2>&1 | awk '/patch quads/ {print $3}')
    t=$(for _ in $(seq "$rounds"); do wall "$bin" render "$out/f.toml" --hider scanline --quiet -o "$out/f.png"; done | median)
    printf '%-10s %10s %10s\n' "$f" "$quads" "$t"
  done
fi

if [ "$what" = pov ] || [ "$what" = all ]; then
  echo "## speed: teapot 2048×1536, 16 spp; POV-Ray 3.7 bicubic_patch, AA depth 3 (+R3, <= 16 spp adaptive)"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  ours=() pov=()
  for i in $(seq "$rounds"); do
    o=$(wall "$bin" render scenes/teapot-pov.toml --quiet -o "$out/ours.png")
    p=$(python3 "$PEERS"/pov_teapot.py scenes/data/teapot 2048 1536 3 "$out/pov.png" | awk '{print $2}')
    echo "round $i: scanrender $o s, povray $p s"
    ours+=("$o") pov+=("$p")
  done
  mo=$(printf '%s\n' "${ours[@]}" | median)
  mp=$(printf '%s\n' "${pov[@]}" | median)
  echo "median scanrender $mo s, povray $mp s, ratio $(echo "$mo/$mp" | bc -l | cut -c1-6)"
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
  if [ -n "${KEEP_IMAGES:-}" ]; then cp "$out/ours.png" "$out/pov.png" "$KEEP_IMAGES"/; fi
fi
