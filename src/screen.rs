//! Screen-space primitives and the primitive table.
//!
//! A triangle is transformed to camera space, clipped against the near and far
//! planes (Sutherland–Hodgman, Foley et al. §3.14 / §6.5.4), projected to raster
//! space and stored as a [`ScreenTri`] in a [`PrimTable`], sorted by the y-min of its
//! bound (the polygon table of Foley Fig. 15.39). The renderer keeps such a table
//! per strip only ([`StripPrims`]): the scene's mesh triangles wait between strips in
//! [`crate::strip_bins`], binned by strip, and a strip builds the records
//! of those it samples.
//!
//! Clipping creates new vertices; each screen vertex keeps its barycentric coordinates
//! in the *source* triangle, so shading interpolates the original attributes.
//!
//! Bicubic patches are not diced here: they wait in a [`PatchTable`] (sorted the same
//! way, by the y-min of their projected control hull) and are subdivided lazily, per
//! strip, by [`crate::patchscan`]; the quads that come out join the strip's table.

use std::borrow::Cow;

use glam::DVec3;

use crate::camera::Projection;
use crate::film::Rect;
use crate::geometry::mesh::TriangleMesh;
use crate::patchscan::{to_camera, DPatch, PatchScan, PatchStats, Quad};
use crate::scene::{Scene, Shape};
use crate::strip_bins::StripBins;

/// A projected triangle. Raster coordinates in f64 (the exact edge tests read them),
/// depths are camera-space distances along the view axis (> near).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenTri {
    pub x: [f64; 3],
    pub y: [f64; 3],
    pub z: [f32; 3],
    /// Barycentric coordinates of each vertex in the source triangle.
    pub bary: [[f32; 3]; 3],
    /// Index of the source object in the scene and of the triangle within the
    /// object's (possibly strip-local) mesh.
    pub object: u32,
    pub tri: u32,
    /// A key unique to the source triangle and stable across strips: hiders break
    /// exact depth ties by it, so a tie resolves the same way in every strip.
    pub key: u64,
}

impl ScreenTri {
    /// Inclusive raster bound (x0, y0, x1, y1).
    pub fn bound(&self) -> (f64, f64, f64, f64) {
        let (x0, x1) = min_max(&self.x);
        let (y0, y1) = min_max(&self.y);
        (x0, y0, x1, y1)
    }
}

fn min_max(v: &[f64; 3]) -> (f64, f64) {
    (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]))
}

/// World-space triangles the hiders shade from, one mesh per object. Mesh objects
/// are borrowed from the scene; patch objects get a strip-local mesh of the quads
/// their subdivision produced for that strip.
#[derive(Debug)]
pub struct WorldTriangles<'a> {
    pub meshes: Vec<Cow<'a, TriangleMesh>>,
}

impl<'a> WorldTriangles<'a> {
    /// The scene's meshes, and its quadrics tessellated for `proj` within the
    /// scene's flatness ([`crate::quadric_mesh`]); patch objects start empty.
    pub fn from_scene(scene: &'a Scene, proj: &Projection) -> Self {
        let flatness = f64::from(scene.render.flatness);
        // The quadrics share one budget of cells, spent in scene order.
        let pixels = u64::from(scene.image.width) * u64::from(scene.image.height);
        let mut budget = crate::quadric_mesh::cell_budget(pixels);
        let meshes = scene
            .objects
            .iter()
            .map(|o| match &o.shape {
                Shape::Mesh(m) => Cow::Borrowed(m),
                Shape::Patches(_) => Cow::Owned(TriangleMesh::default()),
                Shape::Quadric(q) => {
                    let m = crate::quadric_mesh::tessellate(o, q, proj, flatness, budget);
                    budget = budget.saturating_sub(m.indices.len() / 2);
                    Cow::Owned(m)
                }
            })
            .collect();
        WorldTriangles { meshes }
    }

    /// A strip's copy of `global`: meshes and quadrics borrowed, patch objects empty
    /// (the strip fills them with its quads).
    pub fn for_strip(scene: &Scene, global: &'a WorldTriangles<'a>) -> Self {
        let meshes = scene
            .objects
            .iter()
            .zip(&global.meshes)
            .map(|(o, m)| match &o.shape {
                Shape::Patches(_) => Cow::Owned(TriangleMesh::default()),
                _ => Cow::Borrowed(m.as_ref()),
            })
            .collect();
        WorldTriangles { meshes }
    }
}

/// Keys of mesh triangles: object and triangle index. Patch quads set the top bit.
pub(crate) fn mesh_key(object: u32, tri: u32) -> u64 {
    (u64::from(object) << 32) | u64::from(tri)
}

const PATCH_KEY: u64 = 1 << 63;

/// `f64::total_cmp`'s order of `y` as an integer.
pub(crate) fn y_order_key(y: f64) -> i64 {
    let b = y.to_bits() as i64;
    b ^ ((((b >> 63) as u64) >> 1) as i64)
}

/// The projected primitive table.
#[derive(Debug, Default, Clone)]
pub struct PrimTable {
    /// Sorted by y-min (then by key, for determinism) after [`PrimTable::build`] or
    /// [`PrimTable::sort`].
    pub tris: Vec<ScreenTri>,
    /// Triangles dropped entirely (outside near/far, degenerate or back-facing).
    pub culled: u64,
    pub clipped: u64,
}

impl PrimTable {
    /// Projects every mesh triangle of `world` through `proj`. Back faces of one-sided
    /// objects are culled; degenerate (zero-area) projections dropped.
    pub fn build(scene: &Scene, world: &WorldTriangles, proj: &Projection) -> PrimTable {
        let mut table = PrimTable::project(scene, world, proj);
        table.sort();
        table
    }

    /// [`build`](Self::build) without the sort: the triangles in scene order (object,
    /// then triangle).
    fn project(scene: &Scene, world: &WorldTriangles, proj: &Projection) -> PrimTable {
        let mut table = PrimTable::default();
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            if matches!(obj.shape, Shape::Patches(_)) {
                continue;
            }
            let m = proj.stored_to_camera;
            let cam: Vec<DVec3> = mesh
                .positions
                .iter()
                .map(|&p| m.transform_point3(p.as_dvec3()))
                .collect();
            // Each vertex projected once (two divisions), not once per triangle
            // that uses it; for vertices behind the eye the values are never read.
            let ras: Vec<(f64, f64)> = cam.iter().map(|&q| proj.camera_to_raster_f64(q)).collect();
            table.tris.reserve(mesh.indices.len());
            for (ti, t) in mesh.indices.iter().enumerate() {
                let v = t.map(|i| cam[i as usize]);
                let r = t.map(|i| ras[i as usize]);
                let (o, ti) = (oi as u32, ti as u32);
                table.add_with(proj, obj.two_sided, (o, ti, mesh_key(o, ti)), v, Some(r));
            }
        }
        table
    }

    /// Sorts by y-min, ties by key. Keys are unique, so the order is total and an
    /// unstable sort on precomputed keys gives the same table as a stable one (the
    /// comparator that recomputed both bounds was a visible serial cost).
    pub fn sort(&mut self) {
        self.tris
            .sort_by_cached_key(|t| (y_order_key(t.bound().1), t.key));
    }

    /// Adds a camera-space triangle: clipped to [near, far], projected, culled if
    /// back-facing on a one-sided object or degenerate.
    pub fn add(
        &mut self,
        proj: &Projection,
        two_sided: bool,
        object: u32,
        tri: u32,
        key: u64,
        v: [DVec3; 3],
    ) {
        self.add_with(proj, two_sided, (object, tri, key), v, None);
    }

    /// [`add`](Self::add), with the vertices' raster positions when the caller has
    /// them (`camera_to_raster_f64` of `v`, the same bits).
    fn add_with(
        &mut self,
        proj: &Projection,
        two_sided: bool,
        (object, tri, key): (u32, u32, u64),
        v: [DVec3; 3],
        raster: Option<[(f64, f64); 3]>,
    ) {
        let (near, far) = (f64::from(proj.near), f64::from(proj.far));
        // Depths d = -z. Trivially reject outside [near, far].
        let d = v.map(|p| -p.z);
        if d.iter().all(|&d| d < near) || d.iter().all(|&d| d > far) {
            self.culled += 1;
            return;
        }
        let inside = d.iter().all(|&d| d >= near && d <= far);
        let bary = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let id = (object, tri, key);
        if inside {
            let tri = [(v[0], bary[0]), (v[1], bary[1]), (v[2], bary[2])];
            let r = raster.unwrap_or_else(|| v.map(|p| proj.camera_to_raster_f64(p)));
            if !r.iter().any(|&q| proj.beyond_guard_band(q)) {
                self.push_raster(back_sign(proj, two_sided), id, &tri, r);
                return;
            }
        }
        self.clipped += 1;
        let mut poly: Vec<(DVec3, [f32; 3])> = (0..3).map(|i| (v[i], bary[i])).collect();
        poly = clip(&poly, |p| -p.z - near);
        poly = clip(&poly, |p| far + p.z);
        if poly
            .iter()
            .any(|&(p, _)| proj.beyond_guard_band(proj.camera_to_raster_f64(p)))
        {
            for [a, b, c, e] in proj.guard_band_planes() {
                poly = clip(&poly, |p| a * p.x + b * p.y - c * p.z + e);
            }
        }
        if poly.len() < 3 {
            self.culled += 1;
            return;
        }
        for k in 1..poly.len() - 1 {
            self.push(proj, two_sided, id, &[poly[0], poly[k], poly[k + 1]]);
        }
    }

    fn push(
        &mut self,
        proj: &Projection,
        two_sided: bool,
        id: (u32, u32, u64),
        v: &[(DVec3, [f32; 3]); 3],
    ) {
        let r = v.map(|(p, _)| proj.camera_to_raster_f64(p));
        self.push_raster(back_sign(proj, two_sided), id, v, r);
    }

    /// [`push`](Self::push) with the raster positions of `v` given; `back` is the
    /// sign of the raster area of a back face (0: none is culled).
    fn push_raster(
        &mut self,
        back: f64,
        (object, tri, key): (u32, u32, u64),
        v: &[(DVec3, [f32; 3]); 3],
        r: [(f64, f64); 3],
    ) {
        let x = r.map(|r| r.0);
        let y = r.map(|r| r.1);
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        // Counter-clockwise in a y-up view is clockwise in raster (y down): area2 < 0
        // means front-facing (through a camera that does not mirror).
        if area2 == 0.0 || !area2.is_finite() || area2 * back > 0.0 {
            self.culled += 1;
            return;
        }
        self.tris.push(ScreenTri {
            x,
            y,
            z: v.map(|(p, _)| (-p.z) as f32),
            bary: v.map(|(_, b)| b),
            object,
            tri,
            key,
        });
    }
}

/// The sign of a back face's raster area for `push_raster`: 0 for a two-sided
/// object, else positive (counter-clockwise world winding is front-facing), or
/// negative through a mirroring camera.
pub(crate) fn back_sign(proj: &Projection, two_sided: bool) -> f64 {
    if two_sided {
        0.0
    } else if proj.mirrored {
        -1.0
    } else {
        1.0
    }
}

/// One bicubic patch waiting for the scan: its source object and patch, and the
/// raster y range of its control hull. The camera-space control net is not kept
/// ([`TablePatch::camera`] makes it again, the same bits, for each strip that
/// subdivides the patch): at 32 768 patches the nets were 13 MB, written once and
/// read by one or two strips each, and faulting that memory in cost more than
/// transforming 16 points again (docs/benchmarks.md, "Scaling").
#[derive(Clone, Copy, Debug)]
pub struct TablePatch {
    pub object: u32,
    /// Index of the patch within its object.
    pub index: u32,
    pub ymin: f64,
    pub ymax: f64,
}

impl TablePatch {
    /// The patch's control net in camera space (f64).
    pub fn camera(&self, scene: &Scene, proj: &Projection) -> DPatch {
        to_camera(
            &scene_patches(scene, self.object)[self.index as usize],
            proj,
        )
    }
}

/// The patches of patch object `object`.
fn scene_patches(scene: &Scene, object: u32) -> &[crate::geometry::bicubic::BezierPatch] {
    match &scene.objects[object as usize].shape {
        Shape::Patches(ps) => ps,
        _ => unreachable!("the patch table holds patch objects only"),
    }
}

/// All patches of the scene, sorted by the y-min of their projected control hull
/// (−∞ for hulls crossing the near plane, which cannot be projected).
#[derive(Debug, Default)]
pub struct PatchTable {
    pub patches: Vec<TablePatch>,
}

impl PatchTable {
    pub fn build(scene: &Scene, proj: &Projection) -> PatchTable {
        use rayon::prelude::*;
        let near = f64::from(proj.near);
        // The y range of one patch's projected hull (all of y where it crosses the
        // near plane and cannot be projected).
        let entry = |object: usize, index: usize, p: &crate::geometry::bicubic::BezierPatch| {
            let cp = to_camera(p, proj);
            let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
            if cp.cp.iter().any(|q| -q.z < near) {
                (ymin, ymax) = (f64::NEG_INFINITY, f64::INFINITY);
            } else {
                for q in &cp.cp {
                    let y = proj.camera_to_raster_f64(*q).1;
                    ymin = ymin.min(y);
                    ymax = ymax.max(y);
                }
            }
            TablePatch {
                object: object as u32,
                index: index as u32,
                ymin,
                ymax,
            }
        };
        // On a pool (the render's workers), by all of it: each entry is a pure
        // function of its patch, and the keys sorted on are unique, so the table
        // is the same either way.
        let pooled = crate::pool::on_pool();
        let mut patches: Vec<TablePatch> = Vec::new();
        for (oi, o) in scene.objects.iter().enumerate() {
            let Shape::Patches(ps) = &o.shape else {
                continue;
            };
            if pooled {
                patches.par_extend(ps.par_iter().enumerate().map(|(pi, p)| entry(oi, pi, p)));
            } else {
                patches.extend(ps.iter().enumerate().map(|(pi, p)| entry(oi, pi, p)));
            }
        }
        // By y-min, ties in scene order (object, then patch: the order pushed).
        let key = |p: &TablePatch| (y_order_key(p.ymin), p.object, p.index);
        if pooled {
            patches.par_sort_unstable_by_key(key);
        } else {
            patches.sort_unstable_by_key(key);
        }
        PatchTable { patches }
    }

    /// Global id of a patch (for quad keys): its position in the table.
    pub fn len(&self) -> usize {
        self.patches.len()
    }

    pub fn is_empty(&self) -> bool {
        self.patches.is_empty()
    }
}

/// The primitives of one strip: the strip's active mesh triangles plus the quads its
/// patch subdivision produced, with the strip-local meshes those quads shade from.
pub struct StripPrims<'a> {
    pub table: PrimTable,
    pub world: WorldTriangles<'a>,
    pub patch_stats: PatchStats,
}

impl<'a> StripPrims<'a> {
    /// Gathers the strip's primitives: the `active` mesh triangles (slots of
    /// `bins`, in table order), and every active patch subdivided (Lane–Carpenter,
    /// `flatness` pixels) within the sample `region`.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        scene: &'a Scene,
        global_world: &'a WorldTriangles<'a>,
        proj: &Projection,
        bins: &StripBins,
        active: &[u32],
        patches: &PatchTable,
        active_patches: &[u32],
        region: Rect,
    ) -> StripPrims<'a> {
        let mut world = WorldTriangles::for_strip(scene, global_world);
        let mut table = PrimTable {
            tris: active
                .iter()
                .map(|&s| bins.tri(global_world, proj, s))
                .collect(),
            ..Default::default()
        };
        let mut patch_stats = PatchStats::default();
        if !active_patches.is_empty() {
            let bounds = [
                region.x0 as f64,
                region.y0 as f64,
                region.x1 as f64,
                region.y1 as f64,
            ];
            let mut scan = PatchScan::new(proj, f64::from(scene.render.flatness), bounds);
            for &i in active_patches {
                scan.add(patches.patches[i as usize].camera(scene, proj), i);
            }
            let mut quads = Vec::new();
            scan.finish(&mut quads);
            patch_stats = scan.stats;
            for q in &quads {
                let tp = &patches.patches[q.patch as usize];
                let obj = &scene.objects[tp.object as usize];
                let src = scene_patches(scene, tp.object);
                let mesh = world.meshes[tp.object as usize].to_mut();
                add_quad(
                    &mut table,
                    mesh,
                    proj,
                    q,
                    &src[tp.index as usize],
                    tp.object,
                    obj,
                );
            }
            table.sort();
        }
        StripPrims {
            table,
            world,
            patch_stats,
        }
    }
}

/// A flat patch piece into the strip's tables: four vertices (world position, true
/// surface normal from the patch derivatives, (s, t) as texture coordinates) and
/// two triangles split along the (s0,t0)–(s1,t1) diagonal.
fn add_quad(
    table: &mut PrimTable,
    mesh: &mut TriangleMesh,
    proj: &Projection,
    q: &Quad,
    patch: &crate::geometry::bicubic::BezierPatch,
    object: u32,
    obj: &crate::scene::Object,
) {
    let base = mesh.positions.len() as u32;
    let normals = mesh.normals.get_or_insert_with(Vec::new);
    let uvs = mesh.uvs.get_or_insert_with(Vec::new);
    // A reversed surface's front is the other side: normals and winding turn.
    let reversed = obj.parametric.reversed;
    let frame = patch.normal_frame();
    for k in 0..4 {
        let st = q.st[k];
        let n = frame.normal(st.x as f32, st.y as f32);
        normals.push(if reversed { -n } else { n });
        uvs.push(obj.parametric.st_at(st.x as f32, st.y as f32));
        mesh.positions.push(proj.camera_to_stored(q.p[k]).as_vec3());
    }
    let halves = if reversed {
        [[0u32, 2, 1], [0, 3, 2]]
    } else {
        [[0u32, 1, 2], [0, 2, 3]]
    };
    let two_sided = obj.two_sided;
    // The corners projected once for both triangles (the table projects a
    // triangle that lies wholly in depth range; the same bits either way).
    let raster = q.p.map(|p| proj.camera_to_raster_f64(p));
    for (half, tri) in halves.into_iter().enumerate() {
        let ti = mesh.indices.len() as u32;
        mesh.indices.push(tri.map(|i| base + i));
        let key = PATCH_KEY | (q.key << 1) | half as u64;
        table.add_with(
            proj,
            two_sided,
            (object, ti, key),
            tri.map(|i| q.p[i as usize]),
            Some(tri.map(|i| raster[i as usize])),
        );
    }
}

/// Sutherland–Hodgman against one plane: keeps points with `dist(p) ≥ 0`.
fn clip(poly: &[(DVec3, [f32; 3])], dist: impl Fn(DVec3) -> f64) -> Vec<(DVec3, [f32; 3])> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let (a, ba) = poly[i];
        let (b, bb) = poly[(i + 1) % poly.len()];
        let (da, db) = (dist(a), dist(b));
        if da >= 0.0 {
            out.push((a, ba));
        }
        if (da >= 0.0) != (db >= 0.0) {
            // Interpolate from the lexicographically smaller end, so that the two
            // triangles sharing this edge (which see it in opposite directions) get
            // the same crossing point to the bit: no crack along the near plane.
            let ((p, bp, dp), (q, bq, dq)) = if (b.x, b.y, b.z) < (a.x, a.y, a.z) {
                ((b, bb, db), (a, ba, da))
            } else {
                ((a, ba, da), (b, bb, db))
            };
            let t = dp / (dp - dq);
            let tf = t as f32;
            let lerp = |u: f32, v: f32| u + (v - u) * tf;
            out.push((
                p.lerp(q, t),
                [lerp(bp[0], bq[0]), lerp(bp[1], bq[1]), lerp(bp[2], bq[2])],
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_part_in_front_of_near() {
        let poly = vec![
            (DVec3::new(0.0, 0.0, -2.0), [1.0, 0.0, 0.0]),
            (DVec3::new(1.0, 0.0, -2.0), [0.0, 1.0, 0.0]),
            (DVec3::new(0.0, 0.0, 2.0), [0.0, 0.0, 1.0]),
        ];
        let out = clip(&poly, |p| -p.z - 1.0);
        assert_eq!(out.len(), 4);
        for (p, b) in &out {
            assert!(-p.z >= 1.0 - 1e-6);
            // Barycentrics reproduce the point.
            let b = b.map(f64::from);
            let q = poly[0].0 * b[0] + poly[1].0 * b[1] + poly[2].0 * b[2];
            assert!((q - *p).length() < 1e-5);
        }
    }
}
