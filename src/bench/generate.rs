//! Geometry generated at bench time for the primitive-count curves: the same
//! surface on screen, cut into more and more primitives. Nothing here is committed;
//! the files go to the bench's cache folder.
//!
//! - The teapot pre-split: every one of its 32 Bézier patches split by de Casteljau
//!   at the parameter midpoints `levels` times in both directions, 32 · 4^levels
//!   patches describing exactly the same surface.
//! - The bunny subdivided: every triangle cut into n² by dividing its edges into n
//!   equal parts (points on a shared edge shared by both triangles, so the mesh stays
//!   closed and smooth normals stay smooth): 69,451 · n² triangles on the same
//!   polyhedron.

use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::geometry::bicubic::BezierPatch;
use crate::scene::{load_obj, load_teaset};

/// Splits every patch of the teaset file `src` `levels` times in s and t and writes
/// the result to `out` in the same format; returns the patch count.
pub fn split_teaset(src: &Path, levels: u32, out: &Path) -> Result<usize> {
    let patches = split_patches(load_teaset(src)?, levels);
    write_teaset(&patches, out)?;
    Ok(patches.len())
}

/// Every patch split `levels` times at the midpoints of s and t: each into its
/// four quadrants, in (s, t) order, depth first.
fn split_patches(mut patches: Vec<BezierPatch>, levels: u32) -> Vec<BezierPatch> {
    for _ in 0..levels {
        let mut next = Vec::with_capacity(patches.len() * 4);
        for p in &patches {
            let (a, b) = p.split_s();
            for q in [a, b] {
                let (c, d) = q.split_t();
                next.push(c);
                next.push(d);
            }
        }
        patches = next;
    }
    patches
}

/// Writes Newell's teaset format: the patch count, 16 1-based indices per patch,
/// the vertex count, the vertices (shortest round-trip decimals, so the file holds
/// the split control points exactly). Control points shared by neighbouring
/// patches are written once, as in Newell's own file (306 vertices for its 32
/// patches): de Casteljau gives both halves of a split the very same boundary
/// points, so sharing them by their bits loses nothing, and a 32 768-patch file
/// holds 295 k vertices instead of 524 k (13 MB instead of 20).
fn write_teaset(patches: &[BezierPatch], out: &Path) -> Result<()> {
    let f = std::fs::File::create(out).map_err(|e| Error::io(out, e))?;
    let mut w = BufWriter::with_capacity(1 << 20, f);
    let io = |e| Error::io(out, e);
    let mut index: HashMap<[u32; 3], usize> = HashMap::new();
    let mut verts: Vec<Vec3> = Vec::new();
    let nets: Vec<[usize; 16]> = patches
        .iter()
        .map(|p| {
            p.cp.map(|c| {
                *index
                    .entry(c.to_array().map(f32::to_bits))
                    .or_insert_with(|| {
                        verts.push(c);
                        verts.len()
                    })
            })
        })
        .collect();
    writeln!(w, "{}", patches.len()).map_err(io)?;
    for net in &nets {
        let idx: Vec<String> = net.iter().map(usize::to_string).collect();
        writeln!(w, "{}", idx.join(",")).map_err(io)?;
    }
    writeln!(w, "{}", verts.len()).map_err(io)?;
    for c in &verts {
        writeln!(w, "{},{},{}", c.x, c.y, c.z).map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Cuts every triangle of the OBJ `src` into n² and writes positions and faces to
/// the OBJ `out` (normals are left to the renderer, which computes smooth ones);
/// returns (vertices, triangles).
pub fn subdivide_obj(src: &Path, n: u32, out: &Path) -> Result<(usize, usize)> {
    let parts = load_obj(src)?;
    let (mut positions, mut tris) = (Vec::new(), Vec::new());
    for (mesh, _) in parts {
        let base = positions.len() as u32;
        positions.extend(&mesh.positions);
        tris.extend(mesh.indices.iter().map(|t| t.map(|i| i + base)));
    }
    let (positions, tris) = subdivide(&positions, &tris, n.max(1));
    let f = std::fs::File::create(out).map_err(|e| Error::io(out, e))?;
    let mut w = BufWriter::with_capacity(1 << 20, f);
    let io = |e| Error::io(out, e);
    for p in &positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z).map_err(io)?;
    }
    for t in &tris {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).map_err(io)?;
    }
    w.flush().map_err(io)?;
    Ok((positions.len(), tris.len()))
}

/// The n²-subdivision of a triangle mesh (same winding).
pub fn subdivide(positions: &[Vec3], tris: &[[u32; 3]], n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut out = positions.to_vec();
    let mut faces = Vec::with_capacity(tris.len() * (n * n) as usize);
    // Interior points of an edge, keyed by (lower vertex, higher vertex, steps from
    // the lower one), so both triangles of an edge get the same vertex.
    let mut edge: HashMap<(u32, u32, u32), u32> = HashMap::new();
    let nf = n as f32;
    let mut on_edge = |out: &mut Vec<Vec3>, a: u32, b: u32, k: u32| -> u32 {
        if k == 0 {
            return a;
        }
        if k == n {
            return b;
        }
        let key = if a < b { (a, b, k) } else { (b, a, n - k) };
        *edge.entry(key).or_insert_with(|| {
            let (p, q) = (positions[key.0 as usize], positions[key.1 as usize]);
            out.push(p + (q - p) * (key.2 as f32 / nf));
            out.len() as u32 - 1
        })
    };
    let mut idx = vec![0u32; ((n + 1) * (n + 1)) as usize];
    for &[a, b, c] in tris {
        // Point (i, j) is (i·A + j·B + k·C) / n with k = n − i − j.
        for i in 0..=n {
            for j in 0..=n - i {
                let k = n - i - j;
                let v = if k == 0 {
                    on_edge(&mut out, b, a, i)
                } else if j == 0 {
                    on_edge(&mut out, c, a, i)
                } else if i == 0 {
                    on_edge(&mut out, c, b, j)
                } else {
                    let [pa, pb, pc] = [a, b, c].map(|v| positions[v as usize]);
                    out.push((pa * i as f32 + pb * j as f32 + pc * k as f32) / nf);
                    out.len() as u32 - 1
                };
                idx[(i * (n + 1) + j) as usize] = v;
            }
        }
        let at = |i: u32, j: u32| idx[(i * (n + 1) + j) as usize];
        for i in 0..n {
            for j in 0..n - i {
                faces.push([at(i, j), at(i + 1, j), at(i, j + 1)]);
                if i + j + 1 < n {
                    faces.push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
            }
        }
    }
    (out, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subdivision_keeps_the_surface_and_shares_edges() {
        // Two triangles sharing the edge (1, 2): a unit square.
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let t = [[0, 1, 2], [1, 3, 2]];
        for n in [1, 2, 3, 5] {
            let (v, f) = subdivide(&p, &t, n);
            assert_eq!(f.len(), 2 * (n * n) as usize);
            // Vertices of a square grid of n × n cells: (n + 1)², shared edges once.
            assert_eq!(v.len(), ((n + 1) * (n + 1)) as usize, "n = {n}");
            let area: f32 = f
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| v[i as usize]);
                    (b - a).cross(c - a).z * 0.5
                })
                .sum();
            // Every sub-triangle keeps the winding (positive z), total area 1.
            assert!((area - 1.0).abs() < 1e-5, "n = {n}: area {area}");
            assert!(f.iter().all(|t| {
                let [a, b, c] = t.map(|i| v[i as usize]);
                (b - a).cross(c - a).z > 0.0
            }));
        }
    }

    #[test]
    fn split_patches_are_the_same_surface() {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/data/teapot");
        let out = dir.path().join("t");
        assert_eq!(split_teaset(&src, 2, &out).unwrap(), 32 * 16);
        let a = load_teaset(&src).unwrap();
        let b = load_teaset(&out).unwrap();
        // Shared control points are written once: the 32 patches' 16 × 16
        // pieces share their edges (a 13 × 13 lattice per patch, less what
        // neighbouring patches share), and every piece reads back the points
        // de Casteljau made, bit for bit.
        let text = std::fs::read_to_string(&out).unwrap();
        let nverts: usize = text.lines().nth(1 + 32 * 16).unwrap().parse().unwrap();
        assert!(nverts <= 32 * 13 * 13, "{nverts} vertices");
        let want = split_patches(a.clone(), 2);
        assert_eq!(b.len(), want.len());
        for (p, q) in b.iter().zip(&want) {
            assert_eq!(p.cp.map(|c| c.to_array()), q.cp.map(|c| c.to_array()));
        }
        // Pieces come in (s, t) quadrant order, depth first: the second piece of
        // patch 0 is s in [0, 1/4], t in [1/4, 1/2].
        let p = a[0].eval(0.0, 0.25);
        let q = b[1].eval(0.0, 0.0);
        assert!((p - q).length() < 1e-5, "{p} vs {q}");
    }
}
