#!/usr/bin/env bash
# Scan-line hider benchmarks (docs/benchmarks.md, "Scan-line hider").
# Usage: bench/scanline.sh [RUNS]   (default 5; release build; run from the repo root)
# ONLY_SPEED=1: the speed table only; SKIP_SPEED=1 / SKIP_MEMORY=1: leave those out.
# Prints markdown tables: speed vs Mesa llvmpipe and the reference hider (medians of
# RUNS back-to-back rounds, whole process), thread scaling, RMSE vs samples, peak RSS.
set -euo pipefail
cd "$(dirname "$0")/.."
# Peer scripts live beside the checkout (../shared/peers), never at a machine path.
PEERS=${PEERS:-$(cd .. && pwd)/shared/peers}
RUNS=${1:-5}
cargo build --release -q
BIN=target/release/scanrender
OUT=$(mktemp -d)
MESH=scenes/data/stanford-bunny.obj
PEER=$PEERS/gl_render.py
now() { date +%s.%N; }
t() { local a b; a=$(now); "$@" >/dev/null 2>&1; b=$(now); echo "$b - $a" | bc -l; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
# A width-1 box filter is what an MSAA resolve computes: the like-for-like setting
# against the peer's MSAA 4. (The scene's default gaussian is timed separately.)
R4096="render scenes/bunny.toml --width 4096 --height 4096 --samples 4 --filter box --filter-width 1 -q"
G4096="render scenes/bunny.toml --width 4096 --height 4096 --samples 4 -q"
: >"$OUT/peer"; : >"$OUT/scan2"; : >"$OUT/scan1"; : >"$OUT/ref2"; : >"$OUT/gauss2"
for i in $(seq "$RUNS"); do
  [ "${SKIP_SPEED:-}" ] && break
  t python3 "$PEER" "$MESH" 4096 4096 4 "$OUT/peer.png" >>"$OUT/peer"
  t $BIN $R4096 --hider scanline --threads 2 -o "$OUT/s.png" >>"$OUT/scan2"
  t $BIN $R4096 --hider scanline --threads 1 -o "$OUT/s1.png" >>"$OUT/scan1"
  t $BIN $R4096 --hider reference --threads 2 -o "$OUT/r.png" >>"$OUT/ref2"
  t $BIN $G4096 --hider scanline --threads 2 -o "$OUT/g.png" >>"$OUT/gauss2"
done
P=$(median <"$OUT/peer"); S2=$(median <"$OUT/scan2"); S1=$(median <"$OUT/scan1"); R2=$(median <"$OUT/ref2"); G2=$(median <"$OUT/gauss2")
echo "### Speed: bunny 4096², 4 samples, box filter width 1 (= MSAA resolve), whole process, medians of $RUNS rounds"
echo
echo "| run | median (s) |"
echo "|---|---|"
echo "| Mesa llvmpipe (gl_render.py, MSAA 4) | $P |"
echo "| scanrender scanline, 2 threads | $S2 |"
echo "| scanrender scanline, 1 thread | $S1 |"
echo "| scanrender reference, 2 threads | $R2 |"
echo "| scanrender scanline, 2 threads, gaussian width 2 (scene default) | $G2 |"
echo
printf 'scanline / llvmpipe = %.2f×; reference / scanline = %.2f×; 1 thread / 2 threads = %.2f×\n\n' \
  "$(echo "$S2/$P" | bc -l)" "$(echo "$R2/$S2" | bc -l)" "$(echo "$S1/$S2" | bc -l)"
# The same ratios within each round (its runs are back to back, so a slow spell of
# the machine weighs on both sides), then their median over the rounds.
if [ -z "${SKIP_SPEED:-}" ]; then
  pr() { paste "$1" "$2" | awk '{print $1/$2}' | median; }
  printf 'per-round medians: scanline / llvmpipe = %.2f×; reference / scanline = %.2f×; 1 thread / 2 threads = %.2f×\n\n' \
    "$(pr "$OUT/scan2" "$OUT/peer")" "$(pr "$OUT/ref2" "$OUT/scan2")" "$(pr "$OUT/scan1" "$OUT/scan2")"
fi

[ "${ONLY_SPEED:-}" ] && { rm -rf "$OUT"; exit 0; }
echo "### Error vs samples: bunny 512², RMSE vs a 256-sample render (16-bit PNG, 0..1, peers/compare.py)"
echo
$BIN render scenes/bunny.toml --width 512 --height 512 --samples 256 --hider scanline --bit-depth 16 -q -o "$OUT/gt.png"
echo "| samples | RMSE | time (s) |"
echo "|---|---|---|"
for n in 1 4 16 64; do
  tt=$(t $BIN render scenes/bunny.toml --width 512 --height 512 --samples $n --hider scanline --bit-depth 16 -q -o "$OUT/n$n.png")
  e=$(python3 "$PEERS"/compare.py "$OUT/gt.png" "$OUT/n$n.png" | sed 's/.*rmse \([0-9.e-]*\).*/\1/')
  echo "| $n | $e | $tt |"
done
echo

echo "### Antialiasing: jittered point samples vs exact horizontal coverage (bunny 512², 16-bit PNG)"
echo "RMSE vs the 256-sample jittered render above; time = median of 3 whole-process runs."
echo
echo "| coverage | samples (sub-scanlines) | RMSE | time (s) |"
echo "|---|---|---|---|"
for mode in jittered exact; do
  for n in 1 2 4 8 16; do
    [ "$mode" = jittered ] && [ "$n" = 2 -o "$n" = 8 ] && continue
    : >"$OUT/aa"
    for _ in 1 2 3; do
      t $BIN render scenes/bunny.toml --width 512 --height 512 --samples $n --coverage $mode --bit-depth 16 -q -o "$OUT/aa.png" >>"$OUT/aa"
    done
    e=$(python3 "$PEERS"/compare.py "$OUT/gt.png" "$OUT/aa.png" | sed 's/.*rmse \([0-9.e-]*\).*/\1/')
    echo "| $mode | $n | $e | $(median <"$OUT/aa") |"
  done
done
echo

[ "${SKIP_MEMORY:-}" ] && { rm -rf "$OUT"; exit 0; }
echo "### Memory: bunny 16384², 4 samples, peak RSS (/usr/bin/time -v)"
echo
/usr/bin/time -v $BIN render scenes/bunny.toml --width 16384 --height 16384 --samples 4 --hider scanline -q --stats -o "$OUT/big.png" 2>"$OUT/big.txt" || true
RSS=$(grep "Maximum resident" "$OUT/big.txt" | awk '{print $NF}')
GEO=$(grep "geometry bytes" "$OUT/big.txt" | awk '{print $NF}')
WALL=$(grep "Elapsed (wall" "$OUT/big.txt" | awk '{print $NF}')
echo "peak RSS $((RSS / 1024)) MB; mesh footprint $((GEO / 1048576)) MB; wall $WALL"
rm -rf "$OUT"
