//! The per-bucket jittered subpixel z-buffer (Cook et al. 1987 §4, "visibility";
//! Cook 1986 for the stochastic sample positions).
//!
//! Samples are the project's [`SampleBuffer`] over the bucket plus the filter margin,
//! so their positions are the same ones every other hider uses and the margins are
//! recomputed identically by neighbouring buckets. Each micropolygon is tested as its
//! two triangles, in one pass over the samples of their bound, with exact fixed-point
//! edge functions and the top-left rule ([`super::fixed`]), so a sample on an edge
//! shared by two micropolygons (bitwise-identical vertices, which the dicer
//! guarantees also across grids) belongs to exactly one of them. (Only the strata of
//! the bound are visited; a micropolygon covers about one pixel, and its bound most
//! of four.) The candidates' coverage is collected as bits first and the covered
//! ones written afterwards (`Batch`): two loops over set bits per micropolygon.
//!
//! Nearest wins; equal depths go to the smaller (source, split path, micropolygon)
//! key so the result does not depend on the order grids arrive. Partially opaque
//! grids leave fragments that [`ZBuffer::resolve`] sorts by depth and composites front
//! to back over the nearest opaque surface.
//!
//! For occlusion culling the buffer keeps the farthest opaque depth of each 4×4-pixel
//! tile (a one-level hierarchical z, Greene et al. 1993), recomputed lazily.

use glam::Vec3;

use super::fixed::{self, Exact, TriEdges};
use super::grid::{tri_culled, Grid, Upoly, UPOLY_TRIS};
use crate::film::{Rect, SampleBuffer};
use crate::hider::depth::{depth_wins, TIE_EPS};
use crate::hider::transparency::{composite, Layer};
use crate::raster::TriSetup;
use crate::sampler::SamplePattern;
use crate::stats::Stats;

const TILE: i64 = 4;

/// A surface's (source, split path, micropolygon triangle) packed into one integer
/// ([`key`]): ordered as the triple, but compared without a branch per field (the
/// depth test of every covered sample compares two).
type Key = u128;

/// The key of (source `src`, split path `path`, micropolygon triangle `tri`).
#[inline]
fn key(src: u32, path: u64, tri: u32) -> Key {
    (u128::from(src) << 96) | (u128::from(path) << 32) | u128::from(tri)
}

/// The key of a sample nothing has been written to (larger than any real one).
const CLEAR_KEY: Key = u128::MAX;

/// A key as a sample stores it: the index of its grid's (source, split path) in
/// the bucket's [`ZBuffer::surfaces`], shifted up 32 bits, and the triangle. Half
/// the bytes of a [`Key`] for every sample of the bucket (whose arrays outgrow
/// the L2 cache at 64-pixel buckets); the full key is rebuilt only for a depth
/// tie ([`ZBuffer::wins`]).
type Stored = u64;

/// The stored key of a sample nothing has been written to.
const CLEAR_STORED: Stored = u64::MAX;

/// One pixel of a row of a micropolygon's bound: its first stratum column in the
/// bound and how many, its first sample there (in stratum row 0 of the current
/// pixel row), its x origin relative to the bound's (fixed point), and whether an
/// opaque sample of it was written in the current row.
#[derive(Clone, Copy, Debug)]
struct Col {
    px: i64,
    ix0: usize,
    first: usize,
    n: usize,
    dx: i64,
}

/// Candidate samples a batch holds (the width of its coverage masks).
const BATCH: usize = 64;

/// Candidate samples of one micropolygon, tested and waiting to be written
/// ([`ZBuffer::flush`]): per candidate its sample, fixed-point x offset from the
/// bound's origin and stratum row (an index into `dy`); per stratum row its
/// fixed-point y offset; the coverage bits of each triangle.
struct Batch {
    k: [u32; BATCH],
    dx: [i64; BATCH],
    row: [u8; BATCH],
    dy: [i64; BATCH],
    m: [u64; 2],
    n: usize,
    rows: usize,
}

impl Default for Batch {
    fn default() -> Batch {
        Batch {
            k: [0; BATCH],
            dx: [0; BATCH],
            row: [0; BATCH],
            dy: [0; BATCH],
            m: [0; 2],
            n: 0,
            rows: 0,
        }
    }
}

/// What a covered sample of one micropolygon triangle needs: 1/z at its vertices,
/// the grid's shaded colour and opacity and the vertex indices to read them at
/// (the triangle's for smooth shading, the micropolygon's four for the flat
/// mean), and its key. Colours are read only for a sample that is written.
#[derive(Clone, Copy, Debug)]
struct Shade<'g> {
    g: &'g Grid,
    quad: [usize; 4],
    tri: [usize; 3],
    inv_z: [f64; 3],
    key: Key,
    /// `key` as a sample stores it ([`Stored`]).
    stored: Stored,
    smooth: bool,
    opaque: bool,
}

/// The micropolygons [i0, i1) × [j0, j1) of an `nu` × `nv` grid with vertices at
/// (`gx`, `gy`) (row-major, `nu + 1` a row) that can meet `region` (x0, y0, x1,
/// y1): rows whose two vertex rows' y span meets [y0, y1), then, over those,
/// columns whose x span meets [x0, x1) ([`Upoly::meets`]'s test on the spans;
/// `f64::min`/`max` skip NaN as [`Upoly::new`]'s bound does). `None` if none can.
fn window(
    nu: usize,
    nv: usize,
    gx: &[f64],
    gy: &[f64],
    [x0, y0, x1, y1]: [f64; 4],
) -> Option<(usize, usize, usize, usize)> {
    let row = nu + 1;
    let span = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &a| {
                (lo.min(a), hi.max(a))
            })
    };
    let meets = |(lo, hi): (f64, f64), a: f64, b: f64| !(hi < a || lo >= b);
    let (mut j0, mut j1) = (usize::MAX, 0);
    let mut prev = span(&gy[..row]);
    for j in 0..nv {
        let cur = span(&gy[(j + 1) * row..(j + 2) * row]);
        if meets((prev.0.min(cur.0), prev.1.max(cur.1)), y0, y1) {
            j0 = j0.min(j);
            j1 = j + 1;
        }
        prev = cur;
    }
    if j1 == 0 {
        return None;
    }
    // Per vertex column, over the window's vertex rows.
    let (mut i0, mut i1) = (usize::MAX, 0);
    let col = |i: usize| {
        (j0..=j1).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), j| {
            let a = gx[j * row + i];
            (lo.min(a), hi.max(a))
        })
    };
    let mut prev = col(0);
    for i in 0..nu {
        let cur = col(i + 1);
        if meets((prev.0.min(cur.0), prev.1.max(cur.1)), x0, x1) {
            i0 = i0.min(i);
            i1 = i + 1;
        }
        prev = cur;
    }
    (i1 > 0).then_some((i0, i1, j0, j1))
}

/// A partially transparent surface sample: premultiplied colour and opacity
/// (RenderMan's Ci and Oi).
#[derive(Clone, Copy, Debug)]
struct Frag {
    sample: u32,
    z: f32,
    key: Key,
    c: Vec3,
    o: Vec3,
}

pub struct ZBuffer {
    pub s: SampleBuffer,
    key: Vec<Stored>,
    /// The (source, split path) of each grid sampled since the last reset, named by
    /// the samples' [`Stored`] keys.
    surfaces: Vec<(u32, u64)>,
    frags: Vec<Frag>,
    tiles_x: usize,
    tile_zmax: Vec<f32>,
    dirty: Vec<bool>,
    near: f32,
    far: f32,
    /// Fixed-point vertices of the grid being sampled (scratch).
    snapped: Vec<Option<(i64, i64)>>,
    /// 1/z of the grid's vertices (scratch).
    inv_z: Vec<f64>,
    /// Fixed-point x offset (`fixed::sample_x(0, ox)`) of every sample whose
    /// offsets `s` holds (valid wherever `s.ox` is not the not-computed NaN).
    /// (Snapping `s.ox` where it is used instead, to save the array's cache
    /// misses, measured 1 % slower.)
    oxq: Vec<i32>,
    /// Fixed-point y of every stratum row of the buffer (`fixed::sample_y`), laid
    /// out as `s.oy`.
    oyq: Vec<i64>,
    /// The pixels of one row of a bound (scratch of `sample_bound`).
    cols: Vec<Col>,
    /// Candidate samples (scratch of `sample_bound`, taken out while in use).
    batch: Option<Box<Batch>>,
}

impl ZBuffer {
    pub fn new(s: SampleBuffer, near: f32, far: f32) -> ZBuffer {
        let r = s.rect;
        let tiles_x = (r.width() as i64 + TILE - 1) as usize / TILE as usize;
        let tiles_y = (r.height() as i64 + TILE - 1) as usize / TILE as usize;
        let n = s.len();
        let mut zb = ZBuffer {
            s,
            key: vec![CLEAR_STORED; n],
            surfaces: Vec::new(),
            oxq: Vec::new(),
            frags: Vec::new(),
            tiles_x,
            tile_zmax: vec![f32::INFINITY; tiles_x * tiles_y],
            dirty: vec![false; tiles_x * tiles_y],
            near,
            far,
            snapped: Vec::new(),
            inv_z: Vec::new(),
            oyq: Vec::new(),
            cols: Vec::new(),
            batch: Some(Box::default()),
        };
        zb.oxq =
            zb.s.ox
                .iter()
                .map(|&o| {
                    if o.is_nan() {
                        0
                    } else {
                        fixed::sample_x(0, o) as i32
                    }
                })
                .collect();
        zb.fixed_rows();
        zb
    }

    /// Fills `oyq` from the buffer's stratum rows.
    fn fixed_rows(&mut self) {
        let sy = self.s.spp / self.s.sx;
        let y0 = self.s.rect.y0;
        self.oyq.clear();
        self.oyq.extend(
            self.s
                .oy
                .iter()
                .enumerate()
                .map(|(i, &o)| fixed::sample_y(y0 + (i / sy) as i64, o)),
        );
    }

    /// Re-targets the buffer at a new bucket `rect` (sample region), keeping its
    /// allocations: every bucket of a strip reuses one buffer.
    pub fn reset(
        &mut self,
        rect: Rect,
        pattern: &SamplePattern,
        background: Vec3,
        near: f32,
        far: f32,
    ) {
        // Positions are computed, and pixels marked written, only where a
        // micropolygon's bound reaches (see `sample`): the filter then skips the
        // pixels that only clear samples reach, most of a typical bucket.
        // Keys are written only in pixels the buffer marks as written (`hit`
        // follows `ensure_pixel_offsets`), so only those are cleared, as the
        // samples are: every key is then the clear one whatever the next layout.
        let (ow, spp) = (self.s.rect.width(), self.s.spp);
        for row in 0..self.s.rect.height() {
            let (lo, hi) = self.s.dirty_columns(row);
            self.key[(row * ow + lo) * spp..(row * ow + hi) * spp].fill(CLEAR_STORED);
        }
        self.surfaces.clear();
        self.s.reset_lazy(rect, pattern, background);
        self.near = near;
        self.far = far;
        let tiles_x = (rect.width() as i64 + TILE - 1) as usize / TILE as usize;
        let tiles_y = (rect.height() as i64 + TILE - 1) as usize / TILE as usize;
        self.key.resize(self.s.len(), CLEAR_STORED);
        // Every offset is not-computed now; `oxq` is filled with them.
        self.oxq.resize(self.s.len(), 0);
        self.fixed_rows();
        self.frags.clear();
        self.tiles_x = tiles_x;
        self.tile_zmax.clear();
        self.tile_zmax.resize(tiles_x * tiles_y, f32::INFINITY);
        self.dirty.clear();
        self.dirty.resize(tiles_x * tiles_y, false);
    }

    pub fn rect(&self) -> Rect {
        self.s.rect
    }

    /// Pixel range [px0, px1] × [py0, py1] of a raster bound within the buffer.
    fn pixels(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<(i64, i64, i64, i64)> {
        let r = self.s.rect;
        let px0 = (x0.floor() as i64).max(r.x0);
        let px1 = (x1.floor() as i64).min(r.x1 - 1);
        let py0 = (y0.floor() as i64).max(r.y0);
        let py1 = (y1.floor() as i64).min(r.y1 - 1);
        (px0 <= px1 && py0 <= py1).then_some((px0, px1, py0, py1))
    }

    /// Does everything in the buffer's part of the bound lie nearer than `zmin`?
    /// (Then nothing with that bound can win a sample here.)
    pub fn occluded(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, zmin: f32) -> bool {
        let Some((px0, px1, py0, py1)) = self.pixels(x0, y0, x1, y1) else {
            return true;
        };
        let r = self.s.rect;
        let (tx0, tx1) = ((px0 - r.x0) / TILE, (px1 - r.x0) / TILE);
        let (ty0, ty1) = ((py0 - r.y0) / TILE, (py1 - r.y0) / TILE);
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let t = ty as usize * self.tiles_x + tx as usize;
                if self.dirty[t] {
                    self.tile_zmax[t] = self.tile_max(tx, ty);
                    self.dirty[t] = false;
                }
                // Behind by more than the tie band: within it a smaller key wins.
                if self.tile_zmax[t] >= zmin * (1.0 - TIE_EPS) {
                    return false;
                }
            }
        }
        true
    }

    fn tile_max(&self, tx: i64, ty: i64) -> f32 {
        let r = self.s.rect;
        let spp = self.s.spp;
        // Eight running maxima, as a compare and select each, so that the loop
        // vectorises (`f32::max`'s NaN rule keeps it scalar). Depths are never NaN
        // (`hit` drops a NaN depth), so the maximum is the same.
        const LANES: usize = 8;
        let mut m = [f32::NEG_INFINITY; LANES];
        for py in (r.y0 + ty * TILE)..(r.y0 + (ty + 1) * TILE).min(r.y1) {
            let a = self.s.pixel_index(r.x0 + tx * TILE, py);
            let b = self
                .s
                .pixel_index((r.x0 + (tx + 1) * TILE).min(r.x1) - 1, py)
                + spp;
            let mut chunks = self.s.depth[a..b].chunks_exact(LANES);
            for c in &mut chunks {
                for l in 0..LANES {
                    m[l] = if c[l] > m[l] { c[l] } else { m[l] };
                }
            }
            for &d in chunks.remainder() {
                m[0] = if d > m[0] { d } else { m[0] };
            }
        }
        m.into_iter().fold(f32::NEG_INFINITY, f32::max)
    }

    /// Samples the micropolygons of `g` (shaded), whose vertices are at raster
    /// positions (`gx`, `gy`) ([`Grid::raster`]), into the buffer.
    ///
    /// Each micropolygon is tested as its two triangles in one pass over their
    /// common bound, with exact fixed-point edge functions ([`fixed`]); a
    /// triangle with a vertex beyond [`fixed::LIMIT`] goes through the f64 edge
    /// functions of [`crate::raster`] instead.
    pub fn sample_grid(
        &mut self,
        g: &Grid,
        gx: &[f64],
        gy: &[f64],
        smooth: bool,
        stats: &mut Stats,
    ) {
        let r = self.s.rect;
        let region = [r.x0 as f64, r.y0 as f64, r.x1 as f64, r.y1 as f64];
        let opaque = g.o.is_empty();
        let row = g.nu + 1;
        // A grid usually spans several buckets: only the window of micropolygon
        // rows and columns whose vertices' span meets this one is visited (each
        // micropolygon's bound lies in its rows' and columns' spans, so every one
        // that meets the bucket is in the window, and still tested itself).
        let Some((i0, i1, j0, j1)) = window(g.nu, g.nv, gx, gy, region) else {
            return;
        };
        let surface = (self.surfaces.len() as u64) << 32;
        self.surfaces.push((g.src, g.path));
        // Fixed-point vertices, once per grid (a vertex is shared by up to four
        // micropolygons); `None` beyond the fixed-point range or behind the eye.
        // 1/z per vertex, for the perspective-correct depth. (Only the window's
        // vertices are computed; the others are never read.)
        let mut snapped = std::mem::take(&mut self.snapped);
        let mut inv_z = std::mem::take(&mut self.inv_z);
        snapped.resize(gx.len(), None);
        inv_z.resize(gx.len(), 0.0);
        for vj in j0..=j1 {
            for k in vj * row + i0..=vj * row + i1 {
                snapped[k] = fixed::snap(gx[k], gy[k]);
                inv_z[k] = 1.0 / f64::from(-g.p[k].z);
            }
        }
        for j in j0..j1 {
            for i in i0..i1 {
                let q = Upoly::new(i, j, row, gx, gy);
                if !q.meets(region) {
                    continue;
                }
                stats.reyes_upolys_sampled += 1;
                let v = q.v;
                // The shader's test (`tri_culled`, in f64 on the raster positions),
                // so that only triangles whose vertices were shaded are sampled.
                let live = [
                    !tri_culled(&q.xs, &q.ys, UPOLY_TRIS[0], g.back),
                    !tri_culled(&q.xs, &q.ys, UPOLY_TRIS[1], g.back),
                ];
                stats.reyes_upolys_culled += u64::from(!live[0]) + u64::from(!live[1]);
                if !live[0] && !live[1] {
                    continue;
                }
                // Keyed by its place in the whole diced grid, not in the crop.
                let quad = ((g.j0 + j) * g.full_nu + g.i0 + i) as u32;
                let sh = |t: usize| {
                    let tri = UPOLY_TRIS[t].map(|k| v[k]);
                    Shade {
                        g,
                        quad: v,
                        tri,
                        inv_z: tri.map(|k| inv_z[k]),
                        key: key(g.src, g.path, quad * 2 + t as u32),
                        stored: surface | u64::from(quad * 2 + t as u32),
                        smooth,
                        opaque,
                    }
                };
                // The corners the live triangles use, in fixed point; a dead
                // triangle's own corner may be anything (it is not sampled).
                let mut corners = [Some((0, 0)); 4];
                for (t, tri) in UPOLY_TRIS.iter().enumerate() {
                    if live[t] {
                        for &k in tri {
                            corners[k] = snapped[v[k]];
                        }
                    }
                }
                if let [Some(a), Some(b), Some(c), Some(d)] = corners {
                    self.sample_fixed([a, b, c, d], live, &[sh(0), sh(1)], stats);
                } else {
                    for t in 0..2 {
                        if live[t] {
                            let tri = UPOLY_TRIS[t];
                            let tx = tri.map(|k| q.xs[k]);
                            let ty = tri.map(|k| q.ys[k]);
                            self.sample_tri_f64(&tx, &ty, &sh(t), stats);
                        }
                    }
                }
            }
        }
        self.snapped = snapped;
        self.inv_z = inv_z;
    }

    /// The live triangles (`live`) of one micropolygon with fixed-point corners `p`
    /// (v00, v10, v11, v01), in one pass over the samples of their bound.
    fn sample_fixed(
        &mut self,
        p: [(i64, i64); 4],
        live: [bool; 2],
        sh: &[Shade; 2],
        stats: &mut Stats,
    ) {
        let (mut bx0, mut by0, mut bx1, mut by1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for (t, tri) in UPOLY_TRIS.iter().enumerate() {
            if live[t] {
                for &k in tri {
                    bx0 = bx0.min(p[k].0);
                    bx1 = bx1.max(p[k].0);
                    by0 = by0.min(p[k].1);
                    by1 = by1.max(p[k].1);
                }
            }
        }
        if fixed::fits_i64(bx1 - bx0, by1 - by0) {
            self.sample_bound::<i64>(p, live, sh, [bx0, by0, bx1, by1], stats);
        } else {
            self.sample_bound::<i128>(p, live, sh, [bx0, by0, bx1, by1], stats);
        }
    }

    /// [`sample_fixed`](Self::sample_fixed) with edge values in `T`, for the
    /// fixed-point bound `[bx0, by0, bx1, by1]` of the live triangles.
    ///
    /// The candidate samples (those of the bound's strata) are tested in one
    /// pass that only sets bits, up to [`BATCH`] of them; the covered ones are
    /// then visited by their bits ([`ZBuffer::flush`]). A micropolygon's
    /// candidates usually fit one batch, so there are two loops over set bits per
    /// micropolygon rather than two per pixel stratum row: whether a candidate is
    /// covered is a coin toss, and each such loop ends in a mispredicted branch.
    #[inline(always)]
    fn sample_bound<T: Exact>(
        &mut self,
        p: [(i64, i64); 4],
        live: [bool; 2],
        sh: &[Shade; 2],
        [bx0, by0, bx1, by1]: [i64; 4],
        stats: &mut Stats,
    ) {
        let r = self.s.rect;
        // `>>` is floor division by 2^F for negative values too.
        let px0 = (bx0 >> fixed::FX).max(r.x0);
        let px1 = (bx1 >> fixed::FX).min(r.x1 - 1);
        let py0 = (by0 >> fixed::FY).max(r.y0);
        let py1 = (by1 >> fixed::FY).min(r.y1 - 1);
        if px0 > px1 || py0 > py1 {
            return;
        }
        let (x0, y0) = (px0 << fixed::FX, py0 << fixed::FY);
        // A dead (culled or, after snapping, zero-area) triangle gets edges that
        // are negative everywhere, so the loop below needs no test for it.
        let never = TriEdges {
            a: [T::ZERO; 3],
            b: [T::ZERO; 3],
            c: [T::ZERO - T::ONE; 3],
            inv_area: 0.0,
        };
        let edge = |t: usize| {
            // (A dead triangle's corners need not lie in the bound: not set up.)
            if !live[t] {
                return never;
            }
            let [a, b, c] = UPOLY_TRIS[t];
            TriEdges::<T>::new([p[a].0, p[b].0, p[c].0], [p[a].1, p[b].1, p[c].1], x0, y0)
                .unwrap_or(never)
        };
        let edges = [edge(0), edge(1)];
        if edges[0].inv_area == 0.0 && edges[1].inv_area == 0.0 {
            return;
        }
        // 1/zk over twice the area, per triangle and vertex.
        let wz = [0, 1].map(|t| {
            let (iz, ia) = (sh[t].inv_z, edges[t].inv_area);
            [iz[0] * ia, iz[1] * ia, iz[2] * ia]
        });
        let spp = self.s.spp;
        let sx = self.s.sx;
        let sy = spp / sx;
        let w = r.width();
        let sxf = sx as f64;
        let (bxf0, bxf1) = (fixed::to_raster_x(bx0), fixed::to_raster_x(bx1));
        // The pixels of a row of the bound and their stratum columns, the same for
        // every row: column ix's x offsets lie in [ix/sx, (ix+1)/sx) up to rounding
        // (the margin). (Truncation is floor here: negative values clamp to column
        // 0 or skip the pixel either way.)
        let mut cols = std::mem::take(&mut self.cols);
        cols.clear();
        for px in px0..=px1 {
            let pxf = px as f64;
            let ix0 = ((bxf0 - pxf) * sxf - 1e-3).max(0.0) as usize;
            let hi = (bxf1 - pxf) * sxf + 1e-3;
            if hi < 0.0 {
                continue;
            }
            let ix1 = (hi as usize).min(sx - 1);
            if ix1 < ix0 {
                continue;
            }
            cols.push(Col {
                px,
                ix0,
                first: 0,
                n: ix1 - ix0 + 1,
                dx: (px << fixed::FX) - x0,
            });
        }
        let mut b = self.batch.take().unwrap_or_default();
        b.n = 0;
        b.rows = 0;
        b.m = [0; 2];
        let mut tests = 0u64;
        let mut wrote = false;
        for py in py0..=py1 {
            let prow = (py - r.y0) as usize;
            // Stratum rows whose (shared) y lies in the bound: exact in fixed point.
            let ys = &self.oyq[prow * sy..prow * sy + sy];
            let mut iy0 = 0;
            while iy0 < sy && ys[iy0] < by0 {
                iy0 += 1;
            }
            let mut iy1 = sy;
            while iy1 > iy0 && ys[iy1 - 1] > by1 {
                iy1 -= 1;
            }
            if iy0 == iy1 {
                continue;
            }
            for col in cols.iter_mut() {
                let base = (prow * w + (col.px - r.x0) as usize) * spp;
                self.ensure_pixel(base, col.px, py);
                col.first = base + col.ix0;
            }
            for iy in iy0..iy1 {
                // Edge values at the stratum row's start (dx = 0), both triangles.
                let dy = self.oyq[prow * sy + iy] - y0;
                let dyt = T::from_i64(dy);
                let row = [edges[0].row(dyt), edges[1].row(dyt)];
                if b.rows == BATCH {
                    wrote |= self.flush(&mut b, &edges, &wz, sh, stats);
                }
                let mut s = b.rows;
                b.dy[s] = dy;
                b.rows += 1;
                for col in &cols {
                    let first = col.first + iy * sx;
                    tests += col.n as u64;
                    for k in first..first + col.n {
                        if b.n == BATCH {
                            // The row goes on in the next batch, as its first.
                            let dy = b.dy[s];
                            wrote |= self.flush(&mut b, &edges, &wz, sh, stats);
                            (b.dy[0], b.rows, s) = (dy, 1, 0);
                        }
                        // Snapped here rather than kept beside `s.ox`: a multiply
                        // and a conversion cost less than the cache misses of one
                        // more array of the bucket's samples.
                        let dx = col.dx + i64::from(self.oxq[k]);
                        let dxt = T::from_i64(dx);
                        let i = b.n;
                        // Coverage as bits, without a branch per sample.
                        b.m[0] |= u64::from(TriEdges::inside(&edges[0].at(&row[0], dxt))) << i;
                        b.m[1] |= u64::from(TriEdges::inside(&edges[1].at(&row[1], dxt))) << i;
                        b.k[i] = k as u32;
                        b.dx[i] = dx;
                        b.row[i] = s as u8;
                        b.n += 1;
                    }
                }
            }
        }
        wrote |= self.flush(&mut b, &edges, &wz, sh, stats);
        self.batch = Some(b);
        self.cols = cols;
        stats.sample_tests += tests;
        if wrote {
            // The occlusion tiles of the bound's pixels (a tile marked without a
            // write only has its unchanged maximum recomputed).
            let (tx0, tx1) = ((px0 - r.x0) / TILE, (px1 - r.x0) / TILE);
            let (ty0, ty1) = ((py0 - r.y0) / TILE, (py1 - r.y0) / TILE);
            for ty in ty0..=ty1 {
                let t = ty as usize * self.tiles_x;
                self.dirty[t + tx0 as usize..=t + tx1 as usize].fill(true);
            }
        }
    }

    /// The covered samples of the batch `b` (two triangles with `edges` and 1/zk
    /// over twice the area `wz`), found by their bits; empties the batch. Returns
    /// whether an opaque sample was written.
    #[inline(always)]
    fn flush<T: Exact>(
        &mut self,
        b: &mut Batch,
        edges: &[TriEdges<T>; 2],
        wz: &[[f64; 3]; 2],
        sh: &[Shade; 2],
        stats: &mut Stats,
    ) -> bool {
        let mut wrote = false;
        for t in 0..2 {
            let (e, w) = (&edges[t], &wz[t]);
            let mut m = b.m[t];
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let (k, s) = (b.k[i] as usize, b.row[i] as usize);
                let ev = e.at(&e.row(T::from_i64(b.dy[s])), T::from_i64(b.dx[i]));
                // Σ λk/zk with the area folded into wz: one multiply fewer
                // before the depth test.
                let invd = ev[1].to_f64() * w[0] + ev[2].to_f64() * w[1] + ev[0].to_f64() * w[2];
                wrote |= self.hit(k, invd, || e.bary(&ev), &sh[t], stats);
            }
        }
        b.n = 0;
        b.rows = 0;
        b.m = [0; 2];
        wrote
    }

    /// Makes sure the pixel whose first sample is `base`, at (px, py), has its
    /// offsets (and their fixed-point x) and is marked written.
    #[inline(always)]
    fn ensure_pixel(&mut self, base: usize, px: i64, py: i64) {
        let fresh = self.s.ox[base].is_nan();
        self.s.ensure_pixel_offsets(base, px, py);
        if fresh {
            for k in base..base + self.s.spp {
                self.oxq[k] = fixed::sample_x(0, self.s.ox[k]) as i32;
            }
        }
    }

    /// The triangle (`tx`, `ty`) in f64 ([`TriSetup`]), for vertices beyond the
    /// fixed-point range.
    fn sample_tri_f64(&mut self, tx: &[f64; 3], ty: &[f64; 3], sh: &Shade, stats: &mut Stats) {
        let r = self.s.rect;
        let spp = self.s.spp;
        let sx = self.s.sx;
        let sy = spp / sx;
        let w = r.width();
        // Only the edges are used: depth comes from `sh` in `hit`.
        let Some(setup) = TriSetup::new(tx, ty, &[1.0; 3]) else {
            return;
        };
        let (bx0, bx1) = (tx[0].min(tx[1]).min(tx[2]), tx[0].max(tx[1]).max(tx[2]));
        let (by0, by1) = (ty[0].min(ty[1]).min(ty[2]), ty[0].max(ty[1]).max(ty[2]));
        let Some((px0, px1, py0, py1)) = self.pixels(bx0, by0, bx1, by1) else {
            return;
        };
        for py in py0..=py1 {
            let prow = (py - r.y0) as usize;
            let pyf = py as f64;
            for px in px0..=px1 {
                let pxf = px as f64;
                let base = (prow * w + (px - r.x0) as usize) * spp;
                self.s.ensure_pixel_offsets(base, px, py);
                let mut touched = false;
                for iy in 0..sy {
                    let y = pyf + f64::from(self.s.oy[prow * sy + iy]);
                    for k in base + iy * sx..base + iy * sx + sx {
                        let x = pxf + f64::from(self.s.ox[k]);
                        stats.sample_tests += 1;
                        let e = setup.edge_values(x, y);
                        if setup.covers_at(&e) {
                            let l = setup.bary_at(&e);
                            let iz = sh.inv_z;
                            let invd = l[0] * iz[0] + l[1] * iz[1] + l[2] * iz[2];
                            touched |= self.hit(k, invd, || l, sh, stats);
                        }
                    }
                }
                if touched {
                    self.mark(px, py);
                }
            }
        }
    }

    /// A covered sample `k` where 1/z is `invd` (1/z is affine in screen space, so
    /// `Σ λk/zk`: the perspective-correct depth of Heckbert & Moreton 1991) and
    /// `bary` gives the screen barycentrics (called only for a sample that is
    /// written): the hither/yon clip and the depth test with the tie band
    /// ([`depth_wins`]), then the write (opaque) or a fragment (transparent).
    /// Returns whether an opaque sample was written.
    #[inline(always)]
    fn hit(
        &mut self,
        k: usize,
        invd: f64,
        bary: impl FnOnce() -> [f64; 3],
        sh: &Shade,
        stats: &mut Stats,
    ) -> bool {
        // The reciprocal in f32 (the depth is stored in f32; half the latency of
        // the f64 division, which every covered sample waits on).
        let z = 1.0 / invd as f32;
        // Hither/yon clip per sample.
        if z.is_nan() || z < self.near || z > self.far {
            return false;
        }
        if !self.wins(k, z, sh.key) {
            return false;
        }
        let g = sh.g;
        let (c, o) = if sh.smooth {
            let l = bary().map(|w| w as f32);
            let [a, b, cc] = sh.tri;
            let mix = |v: &[Vec3]| v[a] * l[0] + v[b] * l[1] + v[cc] * l[2];
            (mix(&g.c), if sh.opaque { Vec3::ONE } else { mix(&g.o) })
        } else {
            // The micropolygon's mean (flat shading).
            let v = sh.quad;
            let mean = |c: &[Vec3]| (c[v[0]] + c[v[1]] + c[v[2]] + c[v[3]]) * 0.25;
            (mean(&g.c), if sh.opaque { Vec3::ONE } else { mean(&g.o) })
        };
        if sh.opaque {
            self.s.depth[k] = z;
            self.key[k] = sh.stored;
            self.s.color[k] = c;
            self.s.alpha[k] = 1.0;
            true
        } else {
            stats.transparent_fragments += 1;
            self.frags.push(Frag {
                sample: k as u32,
                z,
                key: sh.key,
                c,
                o,
            });
            false
        }
    }

    /// [`depth_wins`] for sample `k`, reading its key only when `z` lies in the tie
    /// band around its depth `cur` (the key array is four times the depth array,
    /// and its cache misses were most of the depth test). Outside the band the
    /// keys cannot matter: for z, cur ≥ 0, rounding being monotone, with
    /// s = 1 − ε, `z < fl(cur·s)` gives `fl(z·s) ≤ z < cur`, a win either way,
    /// and `fl(z·s) > cur` rules out `z < fl(cur·s) ≤ cur`, a loss either way.
    #[inline(always)]
    fn wins(&self, k: usize, z: f32, key: Key) -> bool {
        let cur = self.s.depth[k];
        if z < cur * (1.0 - TIE_EPS) {
            true
        } else if z * (1.0 - TIE_EPS) > cur {
            false
        } else {
            depth_wins(z, key, cur, self.full_key(self.key[k]))
        }
    }

    /// The full key of a stored one.
    #[inline]
    fn full_key(&self, s: Stored) -> Key {
        if s == CLEAR_STORED {
            return CLEAR_KEY;
        }
        let (src, path) = self.surfaces[(s >> 32) as usize];
        key(src, path, s as u32)
    }

    /// Marks the occlusion tile of pixel (px, py) for recomputation.
    #[inline]
    fn mark(&mut self, px: i64, py: i64) {
        let r = self.s.rect;
        let t = ((py - r.y0) / TILE) as usize * self.tiles_x + ((px - r.x0) / TILE) as usize;
        self.dirty[t] = true;
    }

    /// Composites the transparent fragments (front to back, in front of the opaque
    /// surface, until `othreshold`: [`crate::hider::transparency`]) and counts the
    /// samples.
    pub fn resolve(&mut self, stats: &mut Stats, othreshold: f32) {
        stats.samples += self.s.len() as u64;
        stats.samples_covered += self.s.alpha.iter().filter(|&&a| a > 0.0).count() as u64;
        if self.frags.is_empty() {
            return;
        }
        let mut layers: Vec<Layer> = self
            .frags
            .iter()
            .map(|f| Layer {
                sample: f.sample,
                z: f.z,
                key: f.key,
                c: f.c,
                o: f.o,
            })
            .collect();
        composite(&mut self.s, &mut layers, othreshold);
        self.frags.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat grid with vertices on the integer lattice + `off`, covering `[0, n)²`,
    /// and its vertices' raster x and y.
    fn lattice_grid(n: usize, off: f64, skew: bool) -> (Grid, Vec<f64>, Vec<f64>) {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let mut g = Grid {
            nu: n,
            nv: n,
            p: Vec::new(),
            c: Vec::new(),
            o: Vec::new(),
            prim: None,
            i0: 0,
            j0: 0,
            full_nu: n,
            shaded: true,
            displaced: false,
            n: Vec::new(),
            src: 0,
            path: 1,
            object: 0,
            back: 0.0,
            x0: 0.0,
            y0: 0.0,
            x1: n as f64,
            y1: n as f64,
            zmin: 1.0,
        };
        for j in 0..=n {
            for i in 0..=n {
                // Skewed interior vertices still pass through lattice points.
                let dx = if skew && i > 0 && i < n && j % 2 == 1 {
                    0.5
                } else {
                    0.0
                };
                x.push(i as f64 + off + dx);
                y.push(j as f64 + off);
                g.p.push(Vec3::new(0.0, 0.0, -1.0 - 0.01 * (i + j) as f32));
                g.c.push(Vec3::ONE);
            }
        }
        (g, x, y)
    }

    #[test]
    fn every_lattice_sample_is_covered_exactly_once() {
        // Samples at every quarter pixel; micropolygon edges (vertical, horizontal
        // and diagonal) run exactly through them.
        let p = SamplePattern::new(16, 1);
        let rect = Rect {
            x0: 0,
            y0: 0,
            x1: 8,
            y1: 8,
        };
        for skew in [false, true] {
            let mut s = SampleBuffer::new(rect, &p, Vec3::ZERO);
            for k in 0..s.ox.len() {
                s.ox[k] = ((k % 16) % 4) as f32 * 0.25;
            }
            for k in 0..s.oy.len() {
                s.oy[k] = (k % 4) as f32 * 0.25;
            }
            // Split the lattice between two grids sharing a column of vertices.
            let mut zb = ZBuffer::new(s, 0.1, 100.0);
            let mut count = vec![0u32; zb.s.len()];
            let (g, gx, gy) = lattice_grid(8, 0.0, skew);
            let mut st = Stats::default();
            // Count coverage: sample each micropolygon triangle separately by giving
            // every grid the farthest possible depth order check disabled.
            for j in 0..g.nv {
                for i in 0..g.nu {
                    let (mut one, _, _) = lattice_grid(8, 0.0, skew);
                    one.nu = 1;
                    one.nv = 1;
                    let row = g.nu + 1;
                    let v = [
                        j * row + i,
                        j * row + i + 1,
                        (j + 1) * row + i,
                        (j + 1) * row + i + 1,
                    ];
                    let ox: Vec<f64> = v.iter().map(|&k| gx[k]).collect();
                    let oy: Vec<f64> = v.iter().map(|&k| gy[k]).collect();
                    one.p = vec![Vec3::new(0.0, 0.0, -1.0); 4];
                    one.c = vec![Vec3::ONE; 4];
                    one.path = (j * g.nu + i) as u64;
                    zb.s.depth.fill(f32::INFINITY);
                    zb.s.alpha.fill(0.0);
                    zb.key.fill(CLEAR_STORED);
                    zb.sample_grid(&one, &ox, &oy, true, &mut st);
                    for k in 0..count.len() {
                        if zb.s.alpha[k] > 0.0 {
                            count[k] += 1;
                        }
                    }
                }
            }
            for (k, &c) in count.iter().enumerate() {
                assert_eq!(
                    c,
                    1,
                    "skew {skew}: sample {k} at {:?} covered {c}×",
                    zb.s.position(k)
                );
            }
        }
    }

    #[test]
    fn transparent_fragments_composite_front_to_back() {
        let p = SamplePattern::new(1, 1);
        let rect = Rect {
            x0: 0,
            y0: 0,
            x1: 2,
            y1: 2,
        };
        let s = SampleBuffer::new(rect, &p, Vec3::ZERO);
        let mut zb = ZBuffer::new(s, 0.1, 100.0);
        let mut st = Stats::default();
        let (mut back, _, _) = lattice_grid(2, -0.5, false);
        back.nu = 1;
        back.nv = 1;
        let x = [-1.0, 3.0, -1.0, 3.0];
        let y = [-1.0, -1.0, 3.0, 3.0];
        back.p = vec![Vec3::new(0.0, 0.0, -5.0); 4];
        back.c = vec![Vec3::new(0.0, 0.0, 1.0); 4];
        let mut front = back.clone();
        front.p = vec![Vec3::new(0.0, 0.0, -2.0); 4];
        // Premultiplied: red at opacity 0.25.
        front.c = vec![Vec3::new(0.25, 0.0, 0.0); 4];
        front.o = vec![Vec3::splat(0.25); 4];
        front.path = 2;
        // Order must not matter.
        zb.sample_grid(&front, &x, &y, true, &mut st);
        zb.sample_grid(&back, &x, &y, true, &mut st);
        zb.resolve(&mut st, 1.0);
        let c = zb.s.color[0];
        assert!(
            (c.x - 0.25).abs() < 1e-6 && (c.z - 0.75).abs() < 1e-6,
            "{c:?}"
        );
        assert_eq!(zb.s.alpha[0], 1.0);
        assert_eq!(zb.s.depth[0], 2.0);
    }
}
