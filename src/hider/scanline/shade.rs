//! Span-based shading: perspective-correct attribute planes per visible polygon.
//!
//! Along a sub-scanline every attribute A of a planar polygon satisfies: A/z and 1/z
//! are affine in screen x (and y), so the scan-line renderer of Foley et al. §15.6 /
//! §16.2 interpolates them along each visible span and divides once per sample
//! (Heckbert & Moreton, "Interpolation for polygon texture mapping and shading",
//! 1991). Here each polygon that has a visible sample gets its planes once per tile —
//! value at vertex 0 and the two screen derivatives of 1/z, P/z, N/z and uv/z — and a
//! sample costs one multiply-add per attribute plus one division, instead of the
//! reference hider's barycentric set-up and source-mesh lookups per sample.
//!
//! Planes are evaluated from the polygon's own vertex 0 (never accumulated along the
//! span), so a sample's attributes are a pure function of the polygon and the sample
//! position: tiles, strips and thread counts cannot change a bit.
//!
//! Gouraud materials (Foley §16.2.4) light the three vertices and interpolate the
//! colour with the same planes.

use glam::{Vec2, Vec3};

use super::span::NONE;
use super::tables::PolyTable;
use crate::hider::{raw_point, runs, surface_point, HiderContext};
use crate::shading::{shade, Interpolation, ShadeBatch, ShadingContext};
use crate::stats::Stats;

/// A visible sample to shade: sample index and polygon (index into the tile's PT).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PolyHit {
    pub sample: u32,
    pub poly: u32,
    /// Samples `sample .. sample + n` take the colour (a run of one pixel's
    /// sub-scanline on the polygon; 1 where the caller indexes its own storage).
    pub n: u32,
    /// The sample's sub-scanline (its y is `lines[line]`) and raster x.
    pub line: u32,
    pub x: f64,
}

/// Screen-affine functions `v0 + dx·(x − x0) + dy·(y − y0)` of up to `N` values.
/// In f64: toward a horizon 1/z falls to a small fraction of its value at the
/// vertex, and f32 planes lose that difference to cancellation (a checkerboard's
/// squares visibly shifted against the reference).
#[derive(Clone, Copy, Debug)]
struct Planes<const N: usize> {
    v0: [f64; N],
    dx: [f64; N],
    dy: [f64; N],
}

impl<const N: usize> Planes<N> {
    /// The planes through the values `v[k]` at the screen vertices `(x[k], y[k])`.
    fn new(x: &[f64; 3], y: &[f64; 3], v: &[[f64; N]; 3]) -> Self {
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        let (mut dx, mut dy) = ([0f64; N], [0f64; N]);
        for i in 0..N {
            let (d1, d2) = (v[1][i] - v[0][i], v[2][i] - v[0][i]);
            dx[i] = (d1 * (y[2] - y[0]) - d2 * (y[1] - y[0])) / area2;
            dy[i] = ((x[1] - x[0]) * d2 - (x[2] - x[0]) * d1) / area2;
        }
        Planes { v0: v[0], dx, dy }
    }

    #[inline]
    fn eval(&self, ex: f64, ey: f64) -> [f64; N] {
        std::array::from_fn(|i| self.v0[i] + self.dx[i] * ex + self.dy[i] * ey)
    }
}

/// Perspective-correct surface attributes of one polygon: 1/z, then P/z, N/z and
/// uv/z (N only if the mesh has vertex normals).
struct SurfacePlanes {
    x0: f64,
    y0: f64,
    q: Planes<1>,
    /// P.xyz and N.xyz, each divided by z.
    a: Planes<6>,
    /// u and v divided by z (evaluated only for shaders that read them).
    t: Planes<2>,
    has_normals: bool,
    /// Viewer-facing geometric normal, for meshes without normals and degenerate
    /// interpolated ones.
    ng: Vec3,
    /// faceforward: whether the interpolated normal is to be negated. Constant over a
    /// planar triangle (the eye is never in its plane, or it would have no area).
    flip: bool,
}

impl SurfacePlanes {
    fn new(ctx: &HiderContext, prim: u32) -> Self {
        let tri = &ctx.table.tris[prim as usize];
        let pts = tri.bary.map(|w| raw_point(ctx, tri, w));
        let q = tri.z.map(|z| 1.0 / f64::from(z));
        let v = std::array::from_fn(|k| {
            let (p, n) = (pts[k].p, pts[k].n.unwrap_or(Vec3::ZERO));
            [p.x, p.y, p.z, n.x, n.y, n.z].map(|c| f64::from(c) * q[k])
        });
        let uv = std::array::from_fn(|k| pts[k].uv.to_array().map(|c| f64::from(c) * q[k]));
        let ng = pts[0].ng;
        let flip = ng.dot(pts[0].p - ctx.projection.eye) > 0.0;
        let ngn = ng.normalize_or_zero();
        SurfacePlanes {
            x0: tri.x[0],
            y0: tri.y[0],
            q: Planes::new(&tri.x, &tri.y, &q.map(|q| [q])),
            a: Planes::new(&tri.x, &tri.y, &v),
            t: Planes::new(&tri.x, &tri.y, &uv),
            has_normals: pts[0].n.is_some(),
            ng: if flip { -ngn } else { ngn },
            flip,
        }
    }

    /// Position, viewer-facing normal *before normalisation* (zero where the mesh
    /// has none) and texture coordinates at (x, y); the texture coordinates are zero
    /// unless `uv`. [`unit_normals`] finishes the normals of a whole batch.
    #[inline(always)]
    fn eval(&self, x: f64, y: f64, uv: bool) -> (Vec3, Vec3, Vec2) {
        let (ex, ey) = (x - self.x0, y - self.y0);
        let z = 1.0 / self.q.eval(ex, ey)[0];
        let a = self.a.eval(ex, ey).map(|c| (c * z) as f32);
        let t = if uv {
            self.t.eval(ex, ey).map(|c| (c * z) as f32)
        } else {
            [0.0; 2]
        };
        let p = Vec3::new(a[0], a[1], a[2]);
        let n = if !self.has_normals {
            Vec3::ZERO
        } else if self.flip {
            -Vec3::new(a[3], a[4], a[5])
        } else {
            Vec3::new(a[3], a[4], a[5])
        };
        (p, n, Vec2::from_array(t))
    }
}

/// Normalises the interpolated normals `n` of `hits` in place; a zero or degenerate
/// one (or none: the mesh has no normals) becomes its polygon's geometric normal.
/// A pass of its own, apart from the plane evaluation, so that the square roots and
/// divisions of successive points overlap instead of each ending a long chain.
fn unit_normals(n: &mut [Vec3], hits: &[PolyHit], slot: &[u32], planes: &[SurfacePlanes]) {
    for (n, h) in n.iter_mut().zip(hits) {
        let m = n.normalize_or_zero();
        *n = if m != Vec3::ZERO {
            m
        } else {
            planes[slot[h.poly as usize] as usize].ng
        };
    }
}

/// Working storage of [`shade_visible`], reused from tile to tile.
#[derive(Default)]
pub(crate) struct ShadeScratch {
    slot: Vec<u32>,
    planes: Vec<SurfacePlanes>,
    batch: ShadeBatch,
    out: Vec<Vec3>,
    mats: Vec<u32>,
}

/// Shades the visible samples `hits` of one tile: groups them by material, gives
/// each polygon its planes on first use and calls the batch shader once per
/// material. Hands each hit's colour to `write`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade_visible(
    ctx: &HiderContext,
    pt: &PolyTable,
    lines: &[f64],
    hits: &mut [PolyHit],
    sc: &mut ShadeScratch,
    stats: &mut Stats,
    mut write: impl FnMut(&PolyHit, Vec3),
) {
    if hits.is_empty() {
        return;
    }
    let scene = ctx.scene;
    let ShadeScratch {
        slot,
        planes,
        batch,
        out,
        mats,
    } = sc;
    // Each polygon's material, looked up once (three dependent loads) rather than
    // on every comparison below. A scene of one material needs no lookup at all.
    mats.clear();
    let single = scene.materials.len() == 1;
    if !single {
        mats.resize(pt.len(), NONE);
        for h in hits.iter() {
            let m = &mut mats[h.poly as usize];
            if *m == NONE {
                let tri = &ctx.table.tris[pt.prim[h.poly as usize] as usize];
                *m = scene.objects[tri.object as usize].material as u32;
            }
        }
    }
    let mat_of = |h: &PolyHit| {
        if single {
            0
        } else {
            mats[h.poly as usize] as usize
        }
    };
    // Most tiles see one material; sort (stably, keeping span order) only if not.
    let first = mat_of(&hits[0]);
    if !single && hits.iter().any(|h| mat_of(h) != first) {
        hits.sort_by_key(mat_of);
    }
    let sctx = ShadingContext {
        lights: &scene.lights,
        eye: ctx.projection.eye,
    };
    // Polygon → slot in `planes` (NONE until first needed).
    slot.clear();
    slot.resize(pt.len(), NONE);
    planes.clear();
    for (mat, run) in runs(hits, mat_of) {
        let group = &hits[run];
        let material = &scene.materials[mat];
        batch.clear();
        if material.interpolation == Interpolation::Gouraud {
            gouraud(ctx, pt, lines, &sctx, material, group, stats, &mut write);
            continue;
        }
        let uses_uv = material.shader.reads_uv();
        // Sized once and written in place: three checked pushes per point were a
        // visible share of the loop.
        batch.p.resize(group.len(), Vec3::ZERO);
        batch.n.resize(group.len(), Vec3::ZERO);
        batch.uv.resize(group.len(), Vec2::ZERO);
        let dst = batch.p.iter_mut().zip(&mut batch.n).zip(&mut batch.uv);
        for (h, ((bp, bn), buv)) in group.iter().zip(dst) {
            let p = h.poly as usize;
            if slot[p] == NONE {
                slot[p] = planes.len() as u32;
                planes.push(SurfacePlanes::new(ctx, pt.prim[p]));
            }
            let (x, y) = (h.x, lines[h.line as usize]);
            (*bp, *bn, *buv) = planes[slot[p] as usize].eval(x, y, uses_uv);
        }
        unit_normals(&mut batch.n, group, slot, planes);
        out.clear();
        out.resize(batch.len(), Vec3::ZERO);
        shade(&sctx, material, batch, out);
        for (h, c) in group.iter().zip(out.iter()) {
            write(h, *c);
        }
        stats.points_shaded += group.len() as u64;
    }
}

/// Gouraud shading of one material's hits: the three vertices of each visible
/// polygon are lit in one batch and their colours interpolated perspective-correctly.
#[allow(clippy::too_many_arguments)]
fn gouraud(
    ctx: &HiderContext,
    pt: &PolyTable,
    lines: &[f64],
    sctx: &ShadingContext,
    material: &crate::shading::Material,
    group: &[PolyHit],
    stats: &mut Stats,
    write: &mut impl FnMut(&PolyHit, Vec3),
) {
    let mut polys: Vec<u32> = group.iter().map(|h| h.poly).collect();
    polys.sort_unstable();
    polys.dedup();
    let mut batch = ShadeBatch::default();
    for &p in &polys {
        let tri = &ctx.table.tris[pt.prim[p as usize] as usize];
        for w in tri.bary {
            let (p, n, uv) = surface_point(ctx, tri, w);
            batch.push(p, n, uv);
        }
    }
    let mut lit = vec![Vec3::ZERO; batch.len()];
    shade(sctx, material, &batch, &mut lit);
    stats.points_shaded += batch.len() as u64;
    let colour: Vec<(f64, f64, Planes<1>, Planes<3>)> = polys
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let tri = &ctx.table.tris[pt.prim[p as usize] as usize];
            let q = tri.z.map(|z| 1.0 / f64::from(z));
            let c = std::array::from_fn(|k| lit[3 * i + k].to_array().map(|v| f64::from(v) * q[k]));
            (
                tri.x[0],
                tri.y[0],
                Planes::new(&tri.x, &tri.y, &q.map(|q| [q])),
                Planes::new(&tri.x, &tri.y, &c),
            )
        })
        .collect();
    for h in group {
        let i = polys.binary_search(&h.poly).expect("collected above");
        let (x0, y0, q, c) = &colour[i];
        let (x, y) = (h.x, lines[h.line as usize]);
        let (ex, ey) = (x - x0, y - y0);
        let z = 1.0 / q.eval(ex, ey)[0];
        let c = c.eval(ex, ey).map(|v| (v * z) as f32);
        write(h, Vec3::from_array(c));
    }
}
