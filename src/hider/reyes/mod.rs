//! The Reyes hider (`hider = "reyes"`): Cook, Carpenter & Catmull, "The Reyes Image
//! Rendering Architecture", SIGGRAPH 1987; summarised in Foley et al. §16.14.3.
//!
//! ```text
//!  scene ─▶ camera-space primitive table (patches; mesh quads and triangles as
//!             bilinear patches)
//!             │ per strip: the primitives whose bound meets the strip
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

use std::collections::HashMap;

use glam::{Mat4, Vec3};

use self::clip::clip_near;
use self::displace::Adjacency;
use self::grid::{quad_corners, Source};
use self::piece::Piece;
use self::prim::{hull_bound, Bound, Frustum, Prim, View};
use self::qprim::{Placed, QPrim};
use super::{Frame, Hider, HiderContext, StripPixels};
use crate::camera::Projection;
use crate::film::{Rect, SampleBuffer};
use crate::geometry::bicubic::BezierPatch;
use crate::geometry::mesh::TriangleMesh;
use crate::scene::{Scene, Shape};
use crate::stats::Stats;

/// Most micropolygons per grid (RenderMan's default gridsize is 256).
pub const MAX_GRID: u32 = 256;

/// Smallest shading rate diced at (micropolygon area, pixels): a smaller one —
/// scene-wide or an object's — is clamped to it, and the render warns. Work grows
/// as 1/rate (`shading_rate = 1e-6` asked for a million micropolygons a pixel);
/// at 1/64 a micropolygon is already far smaller than a sample at 16 samples per
/// pixel.
pub const MIN_SHADING_RATE: f32 = 1.0 / 64.0;

/// A source primitive, in camera space, with its screen bound.
pub(crate) struct TopPrim {
    pub piece: Top,
    pub src: u32,
    /// `None` when the hull reaches the eye plane (then it meets every strip).
    pub bound: Option<Bound>,
}

/// A top-level piece: a whole patch (or mesh face), or a top-level piece of a
/// quadric (at most 90° each way, see [`qprim`]).
pub(crate) enum Top {
    Patch(BezierPatch),
    Quadric(Box<QPrim>),
}

pub struct ReyesHider {
    pub(crate) prims: Vec<TopPrim>,
    pub(crate) sources: Vec<Source>,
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

/// How many triangles of `mesh` use each (undirected) edge, by vertex index.
fn edge_uses(mesh: &TriangleMesh) -> HashMap<(u32, u32), u32> {
    let mut uses = HashMap::with_capacity(mesh.indices.len() * 3 / 2);
    for t in &mesh.indices {
        for k in 0..3 {
            let (i, j) = (t[k], t[(k + 1) % 3]);
            *uses.entry((i.min(j), i.max(j))).or_insert(0u32) += 1;
        }
    }
    uses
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
    uses: &HashMap<(u32, u32), u32>,
) -> Option<[u32; 4]> {
    let [a, b, c, d] = quad_corners(t1, t2)?;
    if b == d || b == a || b == c || d == a || d == c || a == c {
        return None;
    }
    if uses.get(&(a.min(c), a.max(c))) != Some(&2) {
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

impl ReyesHider {
    /// Builds the camera-space primitive table, sorted by screen bound (top first),
    /// dropping what lies outside `region` (the render window plus filter margin).
    pub fn new(scene: &Scene, proj: &Projection, region: Rect) -> ReyesHider {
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
        let mut prims = Vec::new();
        let mut sources = Vec::new();
        let mut culled = 0;
        let mut adjacency = Adjacency::default();
        let mut add = |patch: BezierPatch, src: Source| {
            let object = src.object() as usize;
            if scene.materials[scene.objects[object].material]
                .displacement
                .is_some()
            {
                // Every source of a displaced object, culled or not: a neighbour's
                // normal along a shared side counts (super::displace).
                adjacency.add(&patch, src);
            }
            let grow = grows[object];
            if frustum.outside(&patch.cp, grow) {
                culled += 1;
                return;
            }
            let bound = hull_bound(&view, &patch.cp, grow);
            prims.push(TopPrim {
                piece: Top::Patch(patch),
                src: sources.len() as u32,
                bound,
            });
            sources.push(src);
        };
        let mut quadric_pieces = Vec::new();
        for (oi, obj) in scene.objects.iter().enumerate() {
            let object = oi as u32;
            match &obj.shape {
                Shape::Patches(ps) => {
                    for (patch, p) in ps.iter().enumerate() {
                        let patch = patch as u32;
                        add(
                            p.transform_about(&m, glam::DVec3::ZERO),
                            Source::Patch { object, patch },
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
                    let cam: Vec<Vec3> =
                        mesh.positions.iter().map(|&p| proj.to_camera(p)).collect();
                    // Displacement works in each source's own parameters, so a
                    // displaced object's triangles are not cut (they eye-split).
                    let clips = scene.materials[obj.material].displacement.is_none();
                    let uses = edge_uses(mesh);
                    let tris = &mesh.indices;
                    let mut ti = 0;
                    while ti < tris.len() {
                        let tri = ti as u32;
                        let too_near =
                            |t: [u32; 3]| clips && t.iter().any(|&i| -cam[i as usize].z < near);
                        let quad = tris
                            .get(ti + 1)
                            .filter(|&&t2| !too_near(tris[ti]) && !too_near(t2))
                            .and_then(|&t2| quad_of(mesh, tris[ti], t2, &uses));
                        if too_near(tris[ti]) {
                            let v = tris[ti];
                            let poly = clip_near(v, v.map(|i| cam[i as usize]), near);
                            for k in 1..poly.len().saturating_sub(1) {
                                add(
                                    triangle_patch(poly[0], poly[k], poly[k + 1]),
                                    Source::Clipped { object, tri },
                                );
                            }
                            ti += 1;
                        } else if let Some(q) = quad {
                            let [a, b, c, d] = q.map(|i| cam[i as usize]);
                            add(quad_patch(a, b, c, d), Source::Quad { object, tri });
                            ti += 2;
                        } else {
                            let [a, b, c] = tris[ti].map(|i| cam[i as usize]);
                            add(triangle_patch(a, b, c), Source::Tri { object, tri });
                            ti += 1;
                        }
                    }
                }
            }
        }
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
                prims.push(TopPrim {
                    bound: piece.bound(&view, grows[object as usize]),
                    piece: Top::Quadric(Box::new(piece)),
                    src,
                });
            }
            if any {
                sources.push(Source::Quadric { object });
            } else {
                culled += 1;
            }
        }
        adjacency.finish(scene);
        let key = |p: &TopPrim| p.bound.map_or(f64::NEG_INFINITY, |b| b.y0);
        prims.sort_by(|a, b| key(a).total_cmp(&key(b)).then(a.src.cmp(&b.src)));
        ReyesHider {
            prims,
            sources,
            sides,
            grows,
            adjacency,
            cam_to_world: proj.camera_to_stored_matrix().as_mat4(),
            culled,
        }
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

    /// Fresh primitives for the strip whose sample rows are [y0, y1].
    pub(crate) fn prims_for(&self, y0: f64, y1: f64) -> impl Iterator<Item = Piece> + '_ {
        self.prims
            .iter()
            .take_while(move |p| p.bound.map_or(true, |b| b.y0 <= y1))
            .filter(move |p| p.bound.map_or(true, |b| b.y1 >= y0))
            .map(|p| match &p.piece {
                Top::Patch(patch) => Piece::Patch(Prim::new(*patch, p.src)),
                Top::Quadric(q) => Piece::Quadric((**q).clone()),
            })
    }
}

impl Hider for ReyesHider {
    fn render_strip(
        &self,
        ctx: &HiderContext,
        frame: &Frame,
        _active: &[u32],
        out: &mut StripPixels,
        stats: &mut Stats,
    ) {
        bucket::render_strip(self, ctx, frame, out, stats);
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
            let uses = edge_uses(m);
            quad_of(m, m.indices[0], m.indices[1], &uses)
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
