#!/usr/bin/env bash
# Shade-tree benchmark (docs/benchmarks.md, "Shade trees"): the bunny at 4096², 4 samples,
# plastic through the compiled graph, against the build before the shade trees (fixed
# shaders), whole process, scan-line and Reyes hiders; and the shading throughput of
# plastic and Cook–Torrance in points per second per core (--stats: points shaded over
# the shading stage's thread time, one thread).
#
# Usage: [BASE_BIN=old-binary] bench/shading.sh [RUNS] [BASE_REV]   (defaults 7 and f155b26; run from the repo root)
# The base revision is checked out in a temporary worktree and built beside this one.
set -euo pipefail
RUNS=${1:-7}
BASE_REV=${2:-f155b26}
cargo build --release -q
BASE_DIR=$(mktemp -d)
OUT=$(mktemp -d)
trap 'git worktree remove --force "$BASE_DIR" >/dev/null 2>&1 || true; rm -rf "$OUT"' EXIT
# A copy, so that a rebuild during the run cannot change the binary under test.
cp target/release/scanrender "$OUT/new"
NEW="$OUT/new"
# BASE_BIN=path skips the base build (a binary built from BASE_REV beforehand).
if [ -n "${BASE_BIN:-}" ]; then
  cp "$BASE_BIN" "$OUT/old"
else
  git worktree add --detach -f "$BASE_DIR" "$BASE_REV" >/dev/null 2>&1
  (cd "$BASE_DIR" && cargo build --release -q --target-dir "$PWD/target")
  cp "$BASE_DIR/target/release/scanrender" "$OUT/old"
fi
OLD="$OUT/old"
now() { date +%s.%N; }
t() { local a b; a=$(now); "$@" >/dev/null 2>&1; b=$(now); echo "$b - $a" | bc -l; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
ARGS="render scenes/bunny.toml --width 4096 --height 4096 --samples 4 -q"
for h in scanline reyes; do : >"$OUT/old-$h"; : >"$OUT/new-$h"; done
for i in $(seq "$RUNS"); do
  for h in scanline reyes; do
    t "$OLD" $ARGS --hider $h -o "$OUT/o.png" >>"$OUT/old-$h"
    t "$NEW" $ARGS --hider $h -o "$OUT/n.png" >>"$OUT/new-$h"
  done
done
echo "### Shade trees: bunny 4096², 4 samples, plastic, whole process, 2 threads, medians of $RUNS interleaved rounds"
echo
echo "| hider | fixed shader ($BASE_REV) (s) | shade tree (s) | ratio | per-round ratio |"
echo "|---|---:|---:|---:|---:|"
for h in scanline reyes; do
  o=$(median <"$OUT/old-$h"); n=$(median <"$OUT/new-$h")
  pr=$(paste "$OUT/new-$h" "$OUT/old-$h" | awk '{print $1/$2}' | median)
  printf '| %s | %.3f | %.3f | %.3f× | %.3f× |\n' "$h" "$o" "$n" "$(echo "$n/$o" | bc -l)" "$pr"
done
echo
# Throughput: one thread, the bunny with plastic and with Cook-Torrance.
python3 - "$OUT/ct.toml" <<'EOF'
import re, sys
s = open("scenes/bunny.toml").read()
s = s.replace('file = "data/', 'file = "' + __import__("os").getcwd() + '/scenes/data/')
s = re.sub(r'shader = "plastic"\ncolor = (.*)\nka = .*\nkd = .*\nks = .*\nexponent = .*',
           r'shader = "cooktorrance"\ncolor = \1\nka = 1.0\nkd = 0.6\nks = 0.4\nroughness = [0.15, 0.4]\nweights = [0.7, 0.3]\nior = 1.8', s)
assert "cooktorrance" in s
open(sys.argv[1], "w").write(s)
EOF
echo "| shader | points shaded | shading thread time (s) | points / s / core |"
echo "|---|---:|---:|---:|"
for pair in "plastic:scenes/bunny.toml" "cooktorrance:$OUT/ct.toml"; do
  name=${pair%%:*}; scene=${pair#*:}
  best=""
  for i in 1 2 3; do
    st=$("$NEW" render "$scene" --width 4096 --height 4096 --samples 4 -q --threads 1 --stats -o "$OUT/t.png" 2>&1)
    pts=$(echo "$st" | awk '/points shaded/ {print $3}')
    sh=$(echo "$st" | awk '$1 == "shade" {print $2}')
    rate=$(echo "$pts / $sh" | bc -l)
    echo "$rate $pts $sh" >>"$OUT/rate-$name"
  done
  read -r rate pts sh < <(sort -g "$OUT/rate-$name" | sed -n 2p)
  printf '| %s | %d | %.3f | %.2f M |\n' "$name" "$pts" "$sh" "$(echo "$rate/1000000" | bc -l)"
done
