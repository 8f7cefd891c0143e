#!/usr/bin/env bash
# Builds the seed corpora in fuzz/corpus/TARGET/ from the repository's scenes and
# data (scenes/), so every target starts from real inputs. Re-run after adding a
# target (give it a case below). Usage: fuzz/seed.sh
set -euo pipefail
cd "$(dirname "$0")"
data=../scenes/data
mk() { mkdir -p "corpus/$1"; }
# Shade trees: every shader of the shipped library.
mk shade_tree
cp ../shaders/*.toml corpus/shade_tree/
# Scenes: every bundled scene, with the 100k-triangle bunny swapped for the
# low-resolution one (a render target run must stay fast), plus the test scenes
# of tests/ written out by hand here.
mk scene_toml; mk render
for s in ../scenes/*.toml; do
  sed 's/stanford-bunny.obj/bunny-lowres.obj/' "$s" > "corpus/scene_toml/$(basename "$s")"
  cp "corpus/scene_toml/$(basename "$s")" "corpus/render/$(basename "$s")"
done
cat > corpus/render/square.toml <<'S'
[image]
width = 16
height = 12
[camera]
eye = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
[[light]]
type = "point"
position = [1.0, 2.0, 3.0]
[[material]]
name = "m"
shader = "checker"
opacity = 0.5
[[object]]
type = "polygon"
material = "m"
vertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]
S
cp corpus/render/square.toml corpus/scene_toml/
# Hostile scenes of the kinds tests/hardening.rs builds: a patch through the eye,
# a control point at 1e19, a floor just under the eye, extreme values.
cat > corpus/render/eye-on-patch.toml <<'S'
[camera]
eye = [0.0, 0.0, 0.16875]
look_at = [1.0, 0.0, 0.0]
near = 0.0001
[[light]]
type = "distant"
direction = [0.0, -1.0, -1.0]
[[object]]
type = "bicubic"
points = [[-1.5, -1.5, 0.0], [-0.5, -1.5, 0.0], [0.5, -1.5, 0.0], [1.5, -1.5, 0.0], [-1.5, -0.5, 0.0], [-0.5, -0.5, 0.3], [0.5, -0.5, 0.6], [1.5, -0.5, 0.0], [-1.5, 0.5, 0.0], [-0.5, 0.5, 0.6], [0.5, 0.5, 0.3], [1.5, 0.5, 0.0], [-1.5, 1.5, 0.0], [-0.5, 1.5, 0.0], [0.5, 1.5, 0.0], [1.5, 1.5, 0.0]]
S
sed 's/\[-0.5, -0.5, 0.3\]/[1e19, -3e18, 2e19]/; s/eye = .*/eye = [0.0, 0.0, 5.0]/; s/look_at = .*/look_at = [0.0, 0.0, 0.0]/' \
  corpus/render/eye-on-patch.toml > corpus/render/far-control-point.toml
cat > corpus/render/floor-under-eye.toml <<'S'
[image]
background = [3e38, 0.3, 0.6]
[render]
hider = "reyes"
flatness = 1e-6
shading_rate = 1e-6
[camera]
eye = [0.0, 0.001, 0.0]
look_at = [0.0, 0.001, -10.0]
near = 0.00001
far = 10000.0
[[light]]
type = "point"
position = [0.0, 1.0, 0.0]
intensity = 3e38
[[object]]
type = "polygon"
vertices = [[-500.0, 0.0, 500.0], [500.0, 0.0, 500.0], [500.0, 0.0, -500.0], [-500.0, 0.0, -500.0]]
transform = [{ scale = [1e30, 1.0, 1e30] }]
S
cp corpus/render/eye-on-patch.toml corpus/render/far-control-point.toml \
  corpus/render/floor-under-eye.toml corpus/scene_toml/
# OBJ (+MTL after a "#MTL" line, see fuzz_targets/obj_mtl.rs).
mk obj_mtl
head -c 20000 "$data/bunny-lowres.obj" > corpus/obj_mtl/bunny-head.obj
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nusemtl red\nf 1/1/1 2/2/1 3/3/1\n\n#MTL\nnewmtl red\nKd 1 0 0\nKs 0.5 0.5 0.5\nNs 20\n' > corpus/obj_mtl/tri-mtl.obj
printf 'v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng a\nf 1 2 3 4\ng b\nf -1 -2 -3\n' > corpus/obj_mtl/quad-groups.obj
# Teaset files as they are.
mk teaset
cp "$data/teapot" "$data/teacup" "$data/teaspoon" corpus/teaset/
# PatchMesh: the header bytes (nu, nv, bases/wraps) and little-endian f32 points
# of the 7×7 B-spline mesh of scenes/patchmesh.toml and a 4×4 Bézier patch.
mk patchmesh
python3 - <<'P'
import struct
def mesh(nu, nv, flags, f):
    pts = [f(u, v) for v in range(nv) for u in range(nu)]
    return bytes([nu - 1, nv - 1, flags]) + b"".join(struct.pack("<3f", *p) for p in pts)
open("corpus/patchmesh/bspline7", "wb").write(
    mesh(7, 7, 1 | 1 << 2, lambda u, v: (u - 3.0, ((u * 7 + v * 3) % 5) * 0.2, v - 3.0)))
open("corpus/patchmesh/bezier4", "wb").write(
    mesh(4, 4, 0, lambda u, v: (u - 1.5, v - 1.5, 0.3 * ((u * v) % 3))))
open("corpus/patchmesh/catmull-wrap", "wb").write(
    mesh(8, 5, 2 | 2 << 2 | 16, lambda u, v: (u * 0.5, v * 0.5, (u % 3) * 0.1)))
P
# RIB: the bundled RIB scenes and the every-request test scene.
mk rib
cp ../scenes/rib/*.rib ../tests/data/rib/*.rib corpus/rib/
for d in corpus/*; do echo "$d: $(ls "$d" | wc -l) files"; done
