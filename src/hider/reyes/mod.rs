//! The Reyes hider (`hider = "reyes"`): Cook, Carpenter & Catmull, "The Reyes Image
//! Rendering Architecture", SIGGRAPH 1987; summarised in Foley et al. §16.14.3.
//!
//! ```text
//!  scene ─▶ source primitives named (patches; mesh quads and triangles as
//!             bilinear patches), binned by the first strip their bound meets
//!             │ per strip: the active ones (strip_bins::BinActivator), each
//!             │ rebuilt in camera space to be filed and again when popped
//!             ▼
//!  bucket ─▶ bound ─▶ cull? ─▶ split ─▶ children to the buckets they start in
//!                              dice ─▶ grid ─▶ shade (the strip's part, SoA) ─▶ sample
//!                                            └─▶ forwarded to later buckets it overlaps
//!  bucket z-buffer ─▶ film::filter_tile ─▶ strip
//! ```
//!
//! * [`prim`]: bounding, frustum culling, split/dice decisions and crack-free edges.
//! * [`grid`]: dicing into structure-of-arrays micropolygon grids and shading them.
//! * [`zbuffer`]: the jittered subpixel z-buffer with fragment lists and tile max-z.
//! * [`bucket`]: the per-strip bucket loop with forwarding and occlusion culling.
//!
//! Strips are rendered in parallel by the strip scheduler and must not share state,
//! so a primitive that spans several strips is split again in each of them: every
//! decision is a pure function of the primitive (never of the strip or bucket), so
//! each strip derives bit-identical micropolygons and the image does not depend on
//! threads, strip height or bucket size. Forwarding of split children and grids
//! happens between the buckets of a strip, as in the paper. A grid that straddles a
//! strip boundary is diced by both strips, but each shades (and keeps) only the
//! vertices of the micropolygons that reach its own sample rows ([`grid`]).
//!
//! The shading rate is an attribute of the object (RenderMan `Attribute
//! "ShadingRate"`): each primitive is split and diced for micropolygons of
//! √rate pixels, with the rate of the object it comes from
//! ([`crate::scene::Object::shading_rate`], inheriting `[render] shading_rate`).

pub mod bucket;
pub mod clip;
pub mod displace;
pub mod fixed;
pub mod grid;
pub mod piece;
pub mod prim;
pub mod qprim;
pub mod zbuffer;

use std::borrow::Cow;

use glam::{Mat4, Vec3};
use rayon::prelude::*;

use self::clip::clip_near;
use self::displace::Adjacency;
use self::grid::{quad_corners, Source};
use self::piece::Piece;
use self::prim::{hull_bound, hull_rows, Bound, Frustum, Prim, View};
use self::qprim::{Placed, QPrim};
use super::{Frame, Hider, HiderContext, StripPixels};
use crate::camera::Projection;
use crate::film::{Rect, SampleBuffer};
use crate::geometry::bicubic::BezierPatch;
use crate::geometry::mesh::TriangleMesh;
use crate::scene::{Scene, Shape};
use crate::stats::Stats;
use crate::strip_bins::Bins;

/// Items bounded at once when binning on several threads ([`ReyesHider::bin`]):
/// 24 B each while they are filed.
const BIN_CHUNK: u32 = 1 << 14;

/// Most micropolygons per grid (RenderMan's default gridsize is 256).
pub const MAX_GRID: u32 = 256;

/// Smallest shading rate diced at (micropolygon area, pixels): a smaller one —
/// scene-wide or an object's — is clamped to it, and the render warns. Work grows
/// as 1/rate (`shading_rate = 1e-6` asked for a million micropolygons a pixel);
/// at 1/64 a micropolygon is already far smaller than a sample at 16 samples per
/// pixel.
pub const MIN_SHADING_RATE: f32 = 1.0 / 64.0;

/// The scene's primitives for the whole render, as the Reyes hider keeps them.
///
/// Nothing of a primitive's geometry is copied: the scene (its meshes and patches)
/// stays the only copy. A top-level piece — a whole patch, a mesh triangle, or two
/// mesh triangles diced as one bilinear quad — is named by its source index alone
/// and rebuilt in camera space ([`ReyesHider::top`]) when a strip files it and
/// again when its bucket pops it, then dropped with its split children and grids.
/// A table of the pieces themselves (a 192-byte Bézier patch, its bound and
/// source, ~240 B) held 1.6 GB for a 5.6 M-triangle mesh (docs/benchmarks.md,
/// "Scaling"). What is kept per piece is its [`Source`] (12 B, which shading reads)
/// and its place in the strip bins ([`Bins`], 5 B), as the scan-line hider keeps
/// its triangles ([`crate::strip_bins`]). The few exceptions are kept whole: a
/// triangle cut at the near plane ([`clip`]) and the top pieces of quadrics
/// ([`qprim`]).
pub struct ReyesHider {
    /// Per source index (the items below `flat` are the sources of that index).
    pub(crate) sources: Vec<Source>,
    /// Items `flat..` are `quadrics[item − flat]` (each with its own source).
    flat: u32,
    quadrics: Vec<QPrim>,
    /// The patches of clipped triangle pieces ([`Source::Clipped`]), by source
    /// index, ascending.
    clipped: Vec<(u32, BezierPatch)>,
    /// Every patch of the patch objects in camera space (`Source::Patch { object,
    /// patch }` is `cam_patches[patch_base[object] + patch]`; culled ones too, so
    /// the index needs no table): as [`ReyesHider::new`] transformed them to cull,
    /// so bit for bit what [`ReyesHider::top`] computed from the scene before. A
    /// piece is rebuilt in every strip that files it and again each time its bucket
    /// pops it, and the 16 control points' f64 transform was the largest part of
    /// that (`transform_about`, 465 of 18 451 perf samples for the teapot split into
    /// 32 768 patches). It costs what the scene's own patches cost (192 B each);
    /// meshes are not cached (12 B a vertex in the scene, but a patch per triangle
    /// here: 1 GB for a 5.6 M-triangle mesh), their 3 or 4 points are cheap to map.
    cam_patches: Vec<BezierPatch>,
    /// Per object: where its patches start in `cam_patches` (for other shapes,
    /// where the next patch object's will).
    patch_base: Vec<u32>,
    /// The items, by the first strip that samples their bound.
    bins: Bins,
    /// Per object: √shading_rate, the micropolygon side in pixels.
    pub(crate) sides: Vec<f64>,
    /// Per object: how far its displacement may move its surface (world units, the
    /// same in camera space): grows every bound and culling test of its primitives.
    pub(crate) grows: Vec<f32>,
    /// The source primitives of displaced objects that share points.
    pub(crate) adjacency: Adjacency,
    pub(crate) cam_to_world: Mat4,
    /// Source primitives culled against the render region at construction.
    pub culled: u64,
}

/// `p + (q − p)·k/3` for k = 1, 2, computed from the canonical (smaller-first) end so
/// that two triangles sharing the edge get bitwise-identical control points.
fn third(p: Vec3, q: Vec3, k: u32) -> Vec3 {
    let swap = (q.x, q.y, q.z) < (p.x, p.y, p.z);
    let (p, q, k) = if swap { (q, p, 3 - k) } else { (p, q, k) };
    if k == 1 {
        p * (2.0 / 3.0) + q * (1.0 / 3.0)
    } else {
        p * (1.0 / 3.0) + q * (2.0 / 3.0)
    }
}

/// The bilinear patch with corners a (s = t = 0), b (s = 1), c (s = t = 1) and
/// d (t = 1), degree-elevated to a bicubic (exact: a bilinear patch is a bicubic
/// whose control points are its values on the 4×4 grid of thirds). The boundary
/// control points of each side depend on that side's two corners only, computed from
/// the canonical end (`third`), so two primitives sharing a side — whichever way
/// round they hold it — get the same edge curve bit for bit, which the crack-free
/// edge rates of [`prim`] rely on. With c = d (a triangle) the side c–d is exactly
/// the point c.
pub fn quad_patch(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> BezierPatch {
    let apex = c == d;
    let mut cp = [c; 16];
    cp[0] = a;
    cp[3] = b;
    cp[1] = third(a, b, 1);
    cp[2] = third(a, b, 2);
    cp[4] = third(a, d, 1);
    cp[8] = third(a, d, 2);
    cp[7] = third(b, c, 1);
    cp[11] = third(b, c, 2);
    if !apex {
        cp[12] = d;
        cp[13] = third(d, c, 1);
        cp[14] = third(d, c, 2);
    }
    for j in 1..3 {
        for i in 1..3 {
            let (s, t) = (i as f32 / 3.0, j as f32 / 3.0);
            let far = if apex { c } else { d * (1.0 - s) + c * s };
            cp[4 * j + i] = (a * (1.0 - s) + b * s) * (1.0 - t) + far * t;
        }
    }
    BezierPatch { cp }
}

/// The triangle (a, b, c) as the degenerate bilinear patch (a, b, c, c): s runs
/// a → b, t runs from edge ab to the apex c.
pub fn triangle_patch(a: Vec3, b: Vec3, c: Vec3) -> BezierPatch {
    quad_patch(a, b, c, c)
}

/// The diagonals of the quads that a mesh's consecutive triangle pairs may form
/// ([`quad_shape`]), with how many triangles of the mesh use each: a pair is one
/// quad only if no third triangle shares its diagonal.
///
/// Kept by lower vertex (a CSR table: 4 B a vertex, 8 B a candidate), not in a
/// map of every edge: that held 8.4 M entries, ~200 MB, for a 5.6 M-triangle mesh
/// while the hider was built, and a map of the candidates alone still ~50 MB and
/// a hash probe per edge.
struct Diagonals {
    /// The candidates (a, c), a < c, of vertex a are `far[start[a]..start[a + 1]]`
    /// (none at all when `start` is empty), with their uses in `uses`.
    start: Vec<u32>,
    far: Vec<u32>,
    uses: Vec<u32>,
}

impl Diagonals {
    /// The diagonals of `pair(ti)` (the quad triangles ti and ti + 1 may form) for
    /// every triangle, counted over all of `mesh`'s triangles.
    fn new(mesh: &TriangleMesh, pair: impl Fn(usize) -> Option<[u32; 4]>) -> Diagonals {
        let lo_hi = |[a, _, c, _]: [u32; 4]| (a.min(c), a.max(c));
        let mut start = vec![0u32; mesh.positions.len() + 1];
        let mut any = false;
        for ti in 0..mesh.indices.len() {
            if let Some(q) = pair(ti) {
                start[lo_hi(q).0 as usize + 1] += 1;
                any = true;
            }
        }
        if !any {
            return Diagonals {
                start: Vec::new(),
                far: Vec::new(),
                uses: Vec::new(),
            };
        }
        for k in 1..start.len() {
            start[k] += start[k - 1];
        }
        // Filled with start[a] as vertex a's cursor, which leaves it at a + 1's
        // start; shifted back after.
        let mut far = vec![0u32; *start.last().unwrap_or(&0) as usize];
        for ti in 0..mesh.indices.len() {
            if let Some(q) = pair(ti) {
                let (a, c) = lo_hi(q);
                far[start[a as usize] as usize] = c;
                start[a as usize] += 1;
            }
        }
        for k in (1..start.len()).rev() {
            start[k] = start[k - 1];
        }
        start[0] = 0;
        let mut d = Diagonals {
            uses: vec![0; far.len()],
            start,
            far,
        };
        for t in &mesh.indices {
            for k in 0..3 {
                let (i, j) = (t[k], t[(k + 1) % 3]);
                // (A diagonal two pairs share is listed twice: both count.)
                for e in d.range(i.min(j)) {
                    if d.far[e] == i.max(j) {
                        d.uses[e] += 1;
                    }
                }
            }
        }
        d
    }

    /// Entries of `far` for lower vertex `a`.
    fn range(&self, a: u32) -> std::ops::Range<usize> {
        match self.start.get(a as usize..a as usize + 2) {
            Some(&[s, e]) => s as usize..e as usize,
            _ => 0..0,
        }
    }

    /// How many triangles use edge a–c, if it is a candidate diagonal.
    fn uses(&self, a: u32, c: u32) -> Option<u32> {
        let (a, c) = (a.min(c), a.max(c));
        self.range(a)
            .find(|&e| self.far[e] == c)
            .map(|e| self.uses[e])
    }
}

/// Relative tolerance for the fourth corner of a paired quad to lie in the plane of
/// the other three (distance over the shared diagonal's length).
const QUAD_PLANARITY: f32 = 1e-5;

/// Do consecutive triangles `t1`, `t2` form a quad that can be diced as one bilinear
/// patch? They must share one edge a–c (held a→c by `t2`, c→a by `t1`, i.e. the same
/// orientation), used by no other triangle, and the quad (a, b, c, d) must be planar
/// and strictly convex. Then the bilinear patch covers exactly the two triangles,
/// and its sides are four of their edges, so neighbours see the same edges as before.
/// Returns the corners (a, b, c, d).
///
/// Meshes arrive triangulated (OBJ faces and polygons as fans (0, i, i + 1)), so a
/// quad face becomes (a, b, c), (a, c, d). A lone triangle is diced as a degenerate
/// quad whose rows shrink towards the apex; splitting across uneven rows limits the
/// waste, but a large wall quad still took 25 % more micropolygons as two triangles
/// than as one bilinear patch (and a grid per triangle where one would do).
fn quad_of(
    mesh: &TriangleMesh,
    t1: [u32; 3],
    t2: [u32; 3],
    diagonals: &Diagonals,
) -> Option<[u32; 4]> {
    let q = quad_shape(mesh, t1, t2)?;
    (diagonals.uses(q[0], q[2]) == Some(2)).then_some(q)
}

/// [`quad_of`] but for the diagonal's uses: the corners of a planar, strictly
/// convex quad that `t1`, `t2` form across a shared edge a–c.
fn quad_shape(mesh: &TriangleMesh, t1: [u32; 3], t2: [u32; 3]) -> Option<[u32; 4]> {
    let [a, b, c, d] = quad_corners(t1, t2)?;
    if b == d || b == a || b == c || d == a || d == c || a == c {
        return None;
    }
    let [pa, pb, pc, pd] = [a, b, c, d].map(|i| mesh.positions[i as usize]);
    let n = (pb - pa).cross(pc - pa);
    let nl = n.length();
    let diag = (pc - pa).length();
    // Planar: d in the plane of (a, b, c).
    if !(nl > 0.0 && diag > 0.0 && (n.dot(pd - pa) / nl).abs() <= QUAD_PLANARITY * diag) {
        return None;
    }
    // Strictly convex: all four corner triangles turn the same way as (a, b, c).
    let turns = [
        (pc - pa).cross(pd - pa),
        (pb - pa).cross(pd - pa),
        (pc - pb).cross(pd - pb),
    ];
    turns.iter().all(|t| t.dot(n) > 0.0).then_some([a, b, c, d])
}

/// A top-level piece as [`ReyesHider::top_ref`] finds it: a patch made from the
/// scene or one the hider holds, or the quadric piece.
enum TopRef<'a> {
    Patch(Cow<'a, BezierPatch>),
    Quadric(&'a QPrim),
}

/// The mesh of object `object`, which a mesh source names.
fn mesh_of(scene: &Scene, object: u32) -> &TriangleMesh {
    match &scene.objects[object as usize].shape {
        Shape::Mesh(mesh) => mesh,
        _ => unreachable!("mesh sources name mesh objects"),
    }
}

impl ReyesHider {
    /// Names the scene's top-level pieces, drops what lies outside `region` (the
    /// render window plus filter margin) and bins the rest by the first of
    /// `strips` (top to bottom, read with `margin` rows either side) that samples
    /// their bound.
    pub fn new(
        scene: &Scene,
        proj: &Projection,
        region: Rect,
        strips: &[Rect],
        margin: i64,
    ) -> ReyesHider {
        let view = View {
            proj,
            eye_d: prim::eye_depth(proj),
        };
        let sides = scene
            .objects
            .iter()
            .map(|o| f64::from(o.shading_rate(&scene.render).max(MIN_SHADING_RATE)).sqrt())
            .collect();
        let grows: Vec<f32> = scene
            .objects
            .iter()
            .map(|o| {
                let m = &scene.materials[o.material];
                if m.displacement.is_some() {
                    m.displacement_bound
                } else {
                    0.0
                }
            })
            .collect();
        let frustum = Frustum::new(
            proj,
            region.x0 as f64,
            region.y0 as f64,
            region.x1 as f64,
            region.y1 as f64,
        );
        let m = proj.stored_to_camera;
        let near = proj.near;
        let parallel = crate::pool::on_pool();
        // At most one source a patch or triangle (quads, two triangles, take one;
        // a clipped triangle's pieces are the exception): reserved, so that the
        // table is not copied as it grows (pages never written stay unmapped).
        let (mut patches, mut others) = (0, 0);
        for o in &scene.objects {
            match &o.shape {
                Shape::Patches(ps) => patches += ps.len(),
                Shape::Mesh(m) => others += m.indices.len(),
                Shape::Quadric(_) => others += 1,
            }
        }
        let mut sources = Vec::with_capacity(patches + others);
        let mut clipped = Vec::new();
        let mut cam_patches = Vec::with_capacity(patches);
        let mut patch_base = Vec::with_capacity(scene.objects.len());
        let mut culled = 0;
        let mut adjacency = Adjacency::default();
        // Keeps the source unless its piece lies outside the region: its index.
        let mut add = |patch: &BezierPatch, src: Source| {
            let object = src.object() as usize;
            if scene.materials[scene.objects[object].material]
                .displacement
                .is_some()
            {
                // Every source of a displaced object, culled or not: a neighbour's
                // normal along a shared side counts (super::displace).
                adjacency.add(patch, src);
            }
            if frustum.outside(&patch.cp, grows[object]) {
                culled += 1;
                return None;
            }
            sources.push(src);
            Some(sources.len() as u32 - 1)
        };
        let mut quadric_pieces = Vec::new();
        for (oi, obj) in scene.objects.iter().enumerate() {
            let object = oi as u32;
            patch_base.push(cam_patches.len() as u32);
            match &obj.shape {
                Shape::Patches(ps) => {
                    let base = cam_patches.len();
                    let cam = |p: &BezierPatch| p.transform_about(&m, glam::DVec3::ZERO);
                    // On a pool, by all of it: the transform and the table's first
                    // touch (a page fault per 21 patches, ~2 µs each here) took
                    // 6 ms on one thread for 32 768 patches.
                    if parallel {
                        cam_patches.par_extend(ps.par_iter().with_min_len(1024).map(cam));
                    } else {
                        cam_patches.extend(ps.iter().map(cam));
                    }
                    for (patch, cam) in cam_patches[base..].iter().enumerate() {
                        add(
                            cam,
                            Source::Patch {
                                object,
                                patch: patch as u32,
                            },
                        );
                    }
                }
                Shape::Quadric(q) => {
                    let placed = Placed {
                        q: *q,
                        m: crate::quadric_mesh::object_to_camera(obj, proj),
                    };
                    quadric_pieces.push((placed, object));
                }
                Shape::Mesh(mesh) => {
                    // Camera-space points are computed where they are used (as
                    // `top` computes them again): a copy of them all held 12 B a
                    // vertex while the mesh was named.
                    let cam = |i: u32| proj.to_camera(mesh.positions[i as usize]);
                    // Displacement works in each source's own parameters, so a
                    // displaced object's triangles are not cut (they eye-split).
                    let clips = scene.materials[obj.material].displacement.is_none();
                    let near_v: Vec<bool> = if clips {
                        (0..mesh.positions.len() as u32)
                            .map(|i| -cam(i).z < near)
                            .collect()
                    } else {
                        Vec::new()
                    };
                    let tris = &mesh.indices;
                    let too_near = |t: [u32; 3]| clips && t.iter().any(|&i| near_v[i as usize]);
                    // The pairs that may be quads, as `quad_of` tests them below.
                    let pair = |ti: usize| {
                        tris.get(ti + 1)
                            .filter(|&&t2| !too_near(tris[ti]) && !too_near(t2))
                            .and_then(|&t2| quad_shape(mesh, tris[ti], t2))
                    };
                    let uses = Diagonals::new(mesh, pair);
                    let mut ti = 0;
                    while ti < tris.len() {
                        let tri = ti as u32;
                        let quad = tris
                            .get(ti + 1)
                            .filter(|&&t2| !too_near(tris[ti]) && !too_near(t2))
                            .and_then(|&t2| quad_of(mesh, tris[ti], t2, &uses));
                        if too_near(tris[ti]) {
                            let v = tris[ti];
                            let poly = clip_near(v, v.map(cam), near);
                            for k in 1..poly.len().saturating_sub(1) {
                                let patch = triangle_patch(poly[0], poly[k], poly[k + 1]);
                                if let Some(src) = add(&patch, Source::Clipped { object, tri }) {
                                    clipped.push((src, patch));
                                }
                            }
                            ti += 1;
                        } else if let Some(q) = quad {
                            let [a, b, c, d] = q.map(cam);
                            add(&quad_patch(a, b, c, d), Source::Quad { object, tri });
                            ti += 2;
                        } else {
                            let [a, b, c] = tris[ti].map(cam);
                            add(&triangle_patch(a, b, c), Source::Tri { object, tri });
                            ti += 1;
                        }
                    }
                }
            }
        }
        let flat = sources.len() as u32;
        let mut quadrics = Vec::new();
        for (placed, object) in quadric_pieces {
            let src = sources.len() as u32;
            let cells = crate::quadric_mesh::start_cells(&placed.q);
            let mut any = false;
            for piece in QPrim::top(placed, cells, src) {
                let (pts, n) = piece.hull();
                if frustum.outside(&pts[..n], grows[object as usize]) {
                    continue;
                }
                any = true;
                quadrics.push(piece);
            }
            if any {
                sources.push(Source::Quadric { object });
            } else {
                culled += 1;
            }
        }
        adjacency.finish(scene);
        let mut h = ReyesHider {
            sources,
            flat,
            quadrics,
            clipped,
            cam_patches,
            patch_base,
            bins: Bins::default(),
            sides,
            grows,
            adjacency,
            cam_to_world: proj.camera_to_stored_matrix().as_mat4(),
            culled,
        };
        h.bins = h.bin(scene, proj, &view, strips, margin);
        h
    }

    /// Bins the items by strip. A strip reads sample rows [sy0, sy1] (its rows
    /// less and plus the margin, both ends included, as `bucket` files pieces);
    /// a piece whose hull reaches the eye plane (no bound) meets every strip.
    fn bin(
        &self,
        scene: &Scene,
        proj: &Projection,
        view: &View,
        strips: &[Rect],
        margin: i64,
    ) -> Bins {
        let sy0: Vec<f64> = strips.iter().map(|s| (s.y0 - margin) as f64).collect();
        let sy1: Vec<f64> = strips.iter().map(|s| (s.y1 + margin) as f64).collect();
        let n = strips.len();
        // The strips whose rows a bound meets (y0 ≤ sy1 and y1 ≥ sy0: both grow
        // down the strips, so they are consecutive). NaN meets none.
        let reach = |b: Option<(f64, f64)>| -> Option<(usize, usize)> {
            let Some((y0, y1)) = b else {
                return (n > 0).then(|| (0, n - 1));
            };
            let first = sy1.partition_point(|&s1| y0 > s1 || y0.is_nan());
            (first < n && y1 >= sy0[first])
                .then(|| (first, sy0.partition_point(|&s0| s0 <= y1) - 1))
        };
        let items = self.items();
        let rows = |item: u32| reach(self.top_rows(scene, proj, view, item));
        // On a pool of more than one thread (`render` builds the hider on the
        // render's workers), each chunk of items is bounded by all of them and
        // then filed in item order, so the bins are the same; the chunk bounds
        // the memory (no per-item table, as `Bins::build` asks).
        let parallel = crate::pool::on_pool();
        let mut chunk = Vec::new();
        Bins::build(
            n,
            |_, f| {
                if !parallel {
                    for item in 0..items {
                        if let Some((first, last)) = rows(item) {
                            f(item, first, last);
                        }
                    }
                    return;
                }
                for lo in (0..items).step_by(BIN_CHUNK as usize) {
                    let hi = lo.saturating_add(BIN_CHUNK).min(items);
                    (lo..hi)
                        .into_par_iter()
                        .with_min_len(1024)
                        .map(rows)
                        .collect_into_vec(&mut chunk);
                    for (item, r) in (lo..hi).zip(&chunk) {
                        if let Some((first, last)) = *r {
                            f(item, first, last);
                        }
                    }
                }
            },
            |item| item,
        )
    }

    /// How many items there are: top-level pieces, named `0..items()`.
    pub(crate) fn items(&self) -> u32 {
        self.flat + self.quadrics.len() as u32
    }

    /// The bins the strips activate items from.
    pub fn bins(&self) -> &Bins {
        &self.bins
    }

    /// The top-level piece `item`, in camera space: rebuilt from the scene by the
    /// arithmetic that named it (so bit for bit the piece a table would hold).
    pub(crate) fn top(&self, scene: &Scene, proj: &Projection, item: u32) -> Piece {
        match self.top_ref(scene, proj, item) {
            TopRef::Patch(patch) => Piece::Patch(Prim::new(patch.into_owned(), item)),
            TopRef::Quadric(q) => Piece::Quadric(q.clone()),
        }
    }

    /// `top(item).bound(view, grow)` without building the piece: a whole patch's
    /// hull ([`Prim::hull`]) is its 16 control points and its edges' ends, which are
    /// four of them, so the bound of the control points is the same bits.
    pub(crate) fn top_bound(
        &self,
        scene: &Scene,
        proj: &Projection,
        view: &View,
        item: u32,
    ) -> Option<Bound> {
        match self.top_ref(scene, proj, item) {
            TopRef::Patch(p) => hull_bound(view, &p.cp, self.grow(item)),
            TopRef::Quadric(q) => q.bound(view, self.grow(q.src)),
        }
    }

    /// The rows `(y0, y1)` of [`ReyesHider::top_bound`] ([`hull_rows`]).
    fn top_rows(
        &self,
        scene: &Scene,
        proj: &Projection,
        view: &View,
        item: u32,
    ) -> Option<(f64, f64)> {
        match self.top_ref(scene, proj, item) {
            TopRef::Patch(p) => hull_rows(view, &p.cp, self.grow(item)),
            TopRef::Quadric(q) => q.bound(view, self.grow(q.src)).map(|b| (b.y0, b.y1)),
        }
    }

    /// `(top(item).src(), top(item).path())`, the identity that orders the piece
    /// among equals in a bucket, without building the piece. It rises with
    /// `item` (so a strip may sort its top pieces by item, `bucket::Top::sort_key`):
    /// sources are numbered as their items are, and a quadric's pieces, which
    /// share its source, by rising path (`QPrim::top`).
    pub(crate) fn top_key(&self, item: u32) -> (u32, u64) {
        match item.checked_sub(self.flat) {
            Some(k) => {
                let q = &self.quadrics[k as usize];
                (q.src, q.path)
            }
            // A whole source primitive: its own source, the root path (`Prim::new`).
            None => (item, 1),
        }
    }

    /// [`ReyesHider::top`] before it is made a piece: the patch (of source `item`)
    /// or the quadric piece.
    fn top_ref(&self, scene: &Scene, proj: &Projection, item: u32) -> TopRef<'_> {
        if item >= self.flat {
            return TopRef::Quadric(&self.quadrics[(item - self.flat) as usize]);
        }
        let cam = |mesh: &TriangleMesh, i: u32| proj.to_camera(mesh.positions[i as usize]);
        let patch = match self.sources[item as usize] {
            Source::Patch { object, patch } => {
                let k = self.patch_base[object as usize] + patch;
                return TopRef::Patch(Cow::Borrowed(&self.cam_patches[k as usize]));
            }
            Source::Tri { object, tri } => {
                let mesh = mesh_of(scene, object);
                let [a, b, c] = mesh.indices[tri as usize].map(|i| cam(mesh, i));
                triangle_patch(a, b, c)
            }
            Source::Quad { object, tri } => {
                let mesh = mesh_of(scene, object);
                let (t1, t2) = (mesh.indices[tri as usize], mesh.indices[tri as usize + 1]);
                let q = quad_corners(t1, t2).expect("quad sources share a diagonal");
                let [a, b, c, d] = q.map(|i| cam(mesh, i));
                quad_patch(a, b, c, d)
            }
            Source::Clipped { .. } => {
                let k = self.clipped.partition_point(|&(s, _)| s < item);
                return TopRef::Patch(Cow::Borrowed(&self.clipped[k].1));
            }
            Source::Quadric { .. } => unreachable!("quadric sources have items of their own"),
        };
        TopRef::Patch(Cow::Owned(patch))
    }

    /// How far displacement may move primitives of source `src`.
    #[inline]
    pub(crate) fn grow(&self, src: u32) -> f32 {
        self.grows[self.sources[src as usize].object() as usize]
    }

    /// Micropolygon side in pixels (√shading_rate of its object) for primitives of
    /// source `src`.
    #[inline]
    pub(crate) fn side(&self, src: u32) -> f64 {
        self.sides[self.sources[src as usize].object() as usize]
    }
}

impl Hider for ReyesHider {
    fn bins(&self) -> Option<&Bins> {
        Some(&self.bins)
    }

    fn render_strip(
        &self,
        ctx: &HiderContext,
        frame: &Frame,
        active: &[u32],
        out: &mut StripPixels,
        stats: &mut Stats,
    ) {
        bucket::render_strip(self, ctx, frame, active, out, stats);
    }

    /// One bucket covering exactly `samples.rect` (used by callers that drive tiles
    /// themselves; the strip path above is the normal one).
    fn render_tile(
        &self,
        ctx: &HiderContext,
        _prims: &[u32],
        samples: &mut SampleBuffer,
        stats: &mut Stats,
    ) {
        bucket::render_samples(self, ctx, samples, stats);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mesh(positions: Vec<Vec3>, indices: Vec<[u32; 3]>) -> TriangleMesh {
        TriangleMesh {
            positions,
            indices,
            ..Default::default()
        }
    }

    fn square(d: Vec3) -> Vec<Vec3> {
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            d,
        ]
    }

    #[test]
    fn fan_quads_pair_and_others_do_not() {
        let quad = |m: &TriangleMesh| {
            let (t1, t2) = (m.indices[0], m.indices[1]);
            let uses = Diagonals::new(m, |ti| (ti == 0).then(|| quad_shape(m, t1, t2))?);
            quad_of(m, t1, t2, &uses)
        };
        // A fan (a, b, c), (a, c, d) of a planar convex quad, in any rotation.
        let d = Vec3::new(-0.2, 1.3, 0.0);
        let m = mesh(square(d), vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(quad(&m), Some([0, 1, 2, 3]));
        let m = mesh(square(d), vec![[1, 2, 0], [2, 3, 0]]);
        assert_eq!(quad(&m), Some([0, 1, 2, 3]));
        // Not planar, not convex, opposite orientations, or the diagonal is shared
        // with a third triangle: no.
        let m = mesh(square(Vec3::new(0.0, 1.0, 0.1)), vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(quad(&m), None);
        let m = mesh(square(Vec3::new(0.8, 0.3, 0.0)), vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(quad(&m), None);
        let m = mesh(square(d), vec![[0, 1, 2], [0, 3, 2]]);
        assert_eq!(quad(&m), None);
        let mut p = square(d);
        p.push(Vec3::new(0.5, 0.5, 1.0));
        let m = mesh(p, vec![[0, 1, 2], [0, 2, 3], [2, 0, 4]]);
        assert_eq!(quad(&m), None);
    }

    /// Every strip activates exactly the items whose bound (as the table of all
    /// pieces held it) meets its sample rows, for several strip heights: the bunny
    /// cut by the near plane (clipped pieces), a floor through it (a quad) and the
    /// teapot's patches.
    #[test]
    fn strips_activate_the_items_whose_bound_meets_them() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/data");
        let text = format!(
            r#"
            [image]
            width = 90
            height = 70
            [render]
            hider = "reyes"
            [camera]
            eye = [-0.0168405, 0.110154, 0.06]
            look_at = [-0.0168405, 0.110154, -0.001537]
            fov_y = 80.0
            near = 0.03
            [[light]]
            type = "ambient"
            [[object]]
            type = "mesh"
            file = "{bunny}"
            [[object]]
            type = "polygon"
            vertices = [[-1.0, 0.05, -1.0], [1.0, 0.05, -1.0], [1.0, 0.05, 1.0], [-1.0, 0.05, 1.0]]
            [[object]]
            type = "patches"
            file = "{teapot}"
            transform = [{{ translate = [0.0, 0.1, -0.3] }}, {{ scale = [0.03, 0.03, 0.03] }}]
            "#,
            bunny = dir.join("stanford-bunny.obj").display(),
            teapot = dir.join("teapot").display(),
        );
        let scene = Scene::from_toml_str(std::path::Path::new("t.toml"), &text).unwrap();
        let proj = scene.projection(90, 70);
        let margin = 2;
        let full = Rect::new(0, 0, 90, 70);
        let mut checked = 0;
        for (strip_h, skip) in [(64, 0), (7, 0), (1, 0), (5, 3)] {
            let strips: Vec<Rect> = (0..70)
                .step_by(strip_h)
                .map(|y| Rect::new(0, y, 90, (y + strip_h as i64).min(70)))
                .skip(skip)
                .collect();
            let h = ReyesHider::new(&scene, &proj, full.grow(margin), &strips, margin);
            assert!(!h.clipped.is_empty());
            assert!(h.sources.iter().any(|s| matches!(s, Source::Quad { .. })));
            let view = View {
                proj: &proj,
                eye_d: prim::eye_depth(&proj),
            };
            let bounds: Vec<Option<Bound>> = (0..h.items())
                .map(|i| match h.top(&scene, &proj, i) {
                    Piece::Patch(p) => hull_bound(&view, &p.patch.cp, h.grow(i)),
                    Piece::Quadric(q) => q.bound(&view, h.grow(q.src)),
                })
                .collect();
            let mut act = crate::strip_bins::BinActivator::new(h.bins());
            for (k, st) in strips.iter().enumerate() {
                let (y0, y1) = ((st.y0 - margin) as f64, (st.y1 + margin) as f64);
                let mut got = act.active_for(k);
                got.sort_unstable();
                let want: Vec<u32> = (0..h.items())
                    .filter(|&i| bounds[i as usize].map_or(true, |b| b.y0 <= y1 && b.y1 >= y0))
                    .collect();
                assert_eq!(got, want, "strip {st:?} of {strip_h} rows");
                checked += got.len();
            }
        }
        assert!(checked > 50_000, "{checked}");
    }

    /// Top pieces' identities rise with their item ([`ReyesHider::top_key`]):
    /// mesh quads and triangles, then several pieces of each quadric.
    #[test]
    fn top_keys_rise_with_the_item() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/rib/quadrics.rib");
        let scene = Scene::load(&path).unwrap();
        let (w, h) = (scene.image.width, scene.image.height);
        let proj = scene.projection(w, h);
        let full = Rect::new(0, 0, i64::from(w), i64::from(h));
        let hd = ReyesHider::new(&scene, &proj, full, &[full], 0);
        assert!(
            hd.flat > 0 && hd.quadrics.len() > 4,
            "{} {}",
            hd.flat,
            hd.quadrics.len()
        );
        for i in 1..hd.items() {
            assert!(hd.top_key(i - 1) < hd.top_key(i), "{i}");
        }
    }

    #[test]
    fn quad_patch_is_the_bilinear_map_and_shares_edges_with_triangles() {
        let [a, b, c, d] = [
            Vec3::new(0.1, 0.2, -3.0),
            Vec3::new(1.3, 0.1, -3.2),
            Vec3::new(1.1, 1.4, -2.9),
            Vec3::new(-0.2, 0.9, -3.1),
        ];
        let q = quad_patch(a, b, c, d);
        for (s, t) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.25, 0.6)] {
            let want = (a * (1.0 - s) + b * s) * (1.0 - t) + (d * (1.0 - s) + c * s) * t;
            assert!((q.eval(s, t) - want).length() < 1e-5, "{s}, {t}");
        }
        // The side b–c, held c → b by a neighbouring triangle (c, b, e).
        let t = triangle_patch(c, b, Vec3::new(2.0, 1.0, -3.0));
        let mut side = t.row(0);
        side.reverse();
        assert_eq!(q.col(3), side);
    }
}
