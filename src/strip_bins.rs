//! Mesh triangles waiting for the strips: every vertex projected once, every
//! triangle binned by the first strip that samples it.
//!
//! The strip scheduler activates a primitive when the scan reaches its y-min and
//! retires it once the scan has passed its y-max (the polygon table and active
//! polygon table of Foley et al. §15.6, Fig. 15.39). A table of every projected
//! triangle for the whole render (`screen::ScreenTri`: raster and camera
//! coordinates, 112 B) plus a y-ordered copy of its bounds held ~150 B per
//! triangle, 1 GB above the geometry for a 5.6 M-triangle mesh. What the whole
//! render keeps here is, per vertex, its raster position and depth (20 B: the values
//! a `ScreenTri` is made of, so a strip rebuilds its triangles bit for bit from
//! them), and per triangle one `u32` in the bin of its first strip. Each strip
//! builds the records of its active triangles only ([`StripBins::tri`]).
//!
//! A triangle that must be clipped (through the near or far plane, or beyond the
//! guard band) is clipped up front, as before, into a side table of records:
//! there are few of them, and the pieces of one triangle must keep their order.
//!
//! Triangles are named by *slots*: mesh triangle `t` of object `o` is slot
//! `tri_base[o] + t`, the clipper's pieces follow all mesh triangles. Within a bin
//! slots are in (y-min, key, slot) order, so a strip's active list — the triangles
//! kept from the strip above followed by its own bin — is in exactly the order a
//! sorted table of all triangles would give (see [`BinActivator::active_for`]).

use crate::camera::Projection;
use crate::film::Rect;
use crate::scene::{Scene, Shape};
use crate::screen::{back_sign, mesh_key, y_order_key, PrimTable, ScreenTri, WorldTriangles};

/// The scene's mesh triangles, projected per vertex and binned by strip.
#[derive(Debug, Default)]
pub struct StripBins {
    /// Per vertex of every mesh object, in scene order: raster x and y (f64, what
    /// the exact edge tests read) and depth d = −z (f32, as `ScreenTri::z` holds it).
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f32>,
    /// Per object: its first triangle slot and its first vertex.
    tri_base: Vec<u32>,
    vert_base: Vec<usize>,
    /// Slots below this are mesh triangles; slot `mesh_slots + i` is
    /// `clipped.tris[i]`.
    mesh_slots: u32,
    clipped: PrimTable,
    /// Bin k is `order[start[k]..start[k + 1]]`.
    order: Vec<u32>,
    start: Vec<usize>,
    /// Per strip, the first sample row it reads (strip y0 less the filter margin).
    sy0: Vec<f64>,
    /// Triangles dropped entirely (outside near/far, degenerate or back-facing).
    pub culled: u64,
    /// Triangles that went through the clipper.
    pub clipped_count: u64,
}

/// Why a mesh triangle has no bound of its own: it is in the clipper's table, or
/// it was culled.
enum NoBound {
    Clipped,
    Culled,
}

impl StripBins {
    /// Projects every mesh triangle of `world` through `proj` and bins it by the
    /// first of `strips` (top to bottom, read with `margin` rows either side) that
    /// samples it; triangles that no strip samples, or that fall outside `region`
    /// in x or above it, are left out. Back faces of one-sided objects are culled,
    /// degenerate (zero-area) projections dropped, as `PrimTable::build` does.
    pub fn build(
        scene: &Scene,
        world: &WorldTriangles,
        proj: &Projection,
        strips: &[Rect],
        margin: i64,
        region: Rect,
    ) -> StripBins {
        let mut bins = StripBins {
            sy0: strips.iter().map(|s| (s.y0 - margin) as f64).collect(),
            ..Default::default()
        };
        let sy1: Vec<f64> = strips.iter().map(|s| (s.y1 + margin) as f64).collect();
        let m = proj.stored_to_camera;
        let (near, far) = (f64::from(proj.near), f64::from(proj.far));
        // Whether each vertex can take the fast path: inside [near, far] and the
        // guard band (only the build needs it).
        let mut simple: Vec<bool> = Vec::new();
        let mut slots = 0u32;
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            bins.tri_base.push(slots);
            bins.vert_base.push(bins.x.len());
            if matches!(obj.shape, Shape::Patches(_)) {
                continue;
            }
            let n = mesh.positions.len();
            bins.x.reserve(n);
            bins.y.reserve(n);
            bins.z.reserve(n);
            simple.reserve(n);
            for p in &mesh.positions {
                let q = m.transform_point3(p.as_dvec3());
                let d = -q.z;
                let r = proj.camera_to_raster_f64(q);
                bins.x.push(r.0);
                bins.y.push(r.1);
                bins.z.push(d as f32);
                simple.push(d >= near && d <= far && !proj.beyond_guard_band(r));
            }
            let vb = bins.vert_base[oi];
            for (ti, t) in mesh.indices.iter().enumerate() {
                if !t.iter().all(|&i| simple[vb + i as usize]) {
                    // The clipper's pieces, from camera-space points computed
                    // exactly as above.
                    let v = t.map(|i| m.transform_point3(mesh.positions[i as usize].as_dvec3()));
                    let (o, ti) = (oi as u32, ti as u32);
                    bins.clipped
                        .add(proj, obj.two_sided, o, ti, mesh_key(o, ti), v);
                }
            }
            slots += mesh.indices.len() as u32;
        }
        bins.mesh_slots = slots;
        bins.culled = bins.clipped.culled;
        bins.clipped_count = bins.clipped.clipped;

        // The first strip sampling a bound, as the scheduler tests it: a bound
        // reaches rows [sy0, sy1) iff y0 < sy1 and y1 >= sy0; one outside the
        // region in x, or above it, is never active.
        let (rx0, ry0, rx1) = (region.x0 as f64, region.y0 as f64, region.x1 as f64);
        let first_strip = |b: [f64; 4]| -> Option<usize> {
            let [x0, y0, x1, y1] = b;
            if !(x1 >= rx0 && x0 < rx1 && y1 >= ry0) {
                return None;
            }
            let k = sy1.partition_point(|&s1| !(y0 < s1));
            (k < sy1.len() && y1 >= bins.sy0[k]).then_some(k)
        };
        // Two passes over the triangles (count, then fill) rather than a stored
        // strip number per triangle: the bound is cheap to recompute, 4 B per
        // triangle is not small at millions of them.
        let mut count = vec![0usize; strips.len() + 1];
        let mut culled = 0u64;
        bins.for_each_bound(scene, world, proj, &simple, |_, b| match b {
            Ok(b) => {
                if let Some(k) = first_strip(b) {
                    count[k + 1] += 1;
                }
            }
            Err(NoBound::Culled) => culled += 1,
            Err(NoBound::Clipped) => {}
        });
        bins.culled += culled;
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; count[strips.len()]];
        bins.for_each_bound(scene, world, proj, &simple, |slot, b| {
            if let Some(k) = b.ok().and_then(first_strip) {
                order[fill[k]] = slot;
                fill[k] += 1;
            }
        });
        // Each bin by (y-min, key, slot): keys are unique to a source triangle,
        // and a clipped triangle's pieces follow each other in slot order.
        let mut keyed: Vec<(i64, u64, u32)> = Vec::new();
        for k in 0..strips.len() {
            let bin = &mut order[count[k]..count[k + 1]];
            keyed.clear();
            keyed.extend(bin.iter().map(|&s| {
                let t = bins.tri(world, s);
                (y_order_key(t.bound().1), t.key, s)
            }));
            keyed.sort_unstable();
            for (o, &(_, _, s)) in bin.iter_mut().zip(&keyed) {
                *o = s;
            }
        }
        bins.order = order;
        bins.start = count;
        bins
    }

    /// Calls `f(slot, bound)` for every triangle slot, in slot order: mesh
    /// triangles on the fast path with their raster bound (x0, y0, x1, y1) or why
    /// they have none, then the clipper's pieces with theirs.
    fn for_each_bound(
        &self,
        scene: &Scene,
        world: &WorldTriangles,
        proj: &Projection,
        simple: &[bool],
        mut f: impl FnMut(u32, Result<[f64; 4], NoBound>),
    ) {
        let mut slot = 0u32;
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            if matches!(obj.shape, Shape::Patches(_)) {
                continue;
            }
            let vb = self.vert_base[oi];
            let back = back_sign(proj, obj.two_sided);
            for t in &mesh.indices {
                let v = t.map(|i| vb + i as usize);
                let b = if v.iter().all(|&i| simple[i]) {
                    self.fast_bound(v, back)
                } else {
                    Err(NoBound::Clipped)
                };
                f(slot, b);
                slot += 1;
            }
        }
        for (i, t) in self.clipped.tris.iter().enumerate() {
            let (x0, y0, x1, y1) = t.bound();
            f(self.mesh_slots + i as u32, Ok([x0, y0, x1, y1]));
        }
    }

    /// The raster bound of the triangle on vertices `v`, or `Culled` when
    /// `PrimTable` would cull it: zero or non-finite raster area, or a back face
    /// (`back`: the sign of a back face's area, 0 when none is culled).
    fn fast_bound(&self, v: [usize; 3], back: f64) -> Result<[f64; 4], NoBound> {
        let x = v.map(|i| self.x[i]);
        let y = v.map(|i| self.y[i]);
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        if area2 == 0.0 || !area2.is_finite() || area2 * back > 0.0 {
            return Err(NoBound::Culled);
        }
        let (x0, x1) = (x[0].min(x[1]).min(x[2]), x[0].max(x[1]).max(x[2]));
        let (y0, y1) = (y[0].min(y[1]).min(y[2]), y[0].max(y[1]).max(y[2]));
        Ok([x0, y0, x1, y1])
    }

    /// The triangle in `slot` as a table record, bit for bit what
    /// `PrimTable::build` makes of it.
    pub fn tri(&self, world: &WorldTriangles, slot: u32) -> ScreenTri {
        if slot >= self.mesh_slots {
            return self.clipped.tris[(slot - self.mesh_slots) as usize];
        }
        // The last object starting at or before the slot (objects without
        // triangles share their successor's start).
        let o = self.tri_base.partition_point(|&b| b <= slot) - 1;
        let ti = slot - self.tri_base[o];
        let vb = self.vert_base[o];
        let v = world.meshes[o].indices[ti as usize].map(|i| vb + i as usize);
        let o = o as u32;
        ScreenTri {
            x: v.map(|i| self.x[i]),
            y: v.map(|i| self.y[i]),
            z: v.map(|i| self.z[i]),
            bary: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            object: o,
            tri: ti,
            key: mesh_key(o, ti),
        }
    }

    /// The y-max of the triangle in `slot`.
    fn y_max(&self, world: &WorldTriangles, slot: u32) -> f64 {
        if slot >= self.mesh_slots {
            return self.clipped.tris[(slot - self.mesh_slots) as usize]
                .bound()
                .3;
        }
        let o = self.tri_base.partition_point(|&b| b <= slot) - 1;
        let vb = self.vert_base[o];
        let t = world.meshes[o].indices[(slot - self.tri_base[o]) as usize];
        let y = t.map(|i| self.y[vb + i as usize]);
        y[0].max(y[1]).max(y[2])
    }

    /// Bytes held for the whole render (what `--stats` and the memory estimate
    /// count as the triangle tables).
    pub fn bytes(&self) -> usize {
        use std::mem::size_of_val;
        size_of_val(self.x.as_slice())
            + size_of_val(self.y.as_slice())
            + size_of_val(self.z.as_slice())
            + size_of_val(self.order.as_slice())
            + size_of_val(self.clipped.tris.as_slice())
    }
}

/// The active triangles strip by strip: a strip's bin joins the triangles kept
/// from the strip above, which leave once the strip's rows have passed their y-max.
pub struct BinActivator<'a> {
    bins: &'a StripBins,
    world: &'a WorldTriangles<'a>,
    next: usize,
    /// Active slots with their y-max.
    active: Vec<(u32, f64)>,
}

impl<'a> BinActivator<'a> {
    pub fn new(bins: &'a StripBins, world: &'a WorldTriangles<'a>) -> Self {
        BinActivator {
            bins,
            world,
            next: 0,
            active: Vec::new(),
        }
    }

    /// The slots active in strip `k`, in (y-min, key, slot) order. Strips must be
    /// asked for in order, from 0.
    ///
    /// The order holds because every triangle kept from above has its y-min
    /// before the previous strip's last sample row, and every triangle of bin `k`
    /// at or after it (else it would have been in an earlier bin).
    pub fn active_for(&mut self, k: usize) -> Vec<u32> {
        assert_eq!(k, self.next, "strips are activated top to bottom");
        self.next += 1;
        let sy0 = self.bins.sy0[k];
        self.active.retain(|&(_, y1)| y1 >= sy0);
        let bin = &self.bins.order[self.bins.start[k]..self.bins.start[k + 1]];
        let (bins, world) = (self.bins, self.world);
        self.active
            .extend(bin.iter().map(|&s| (s, bins.y_max(world, s))));
        self.active.iter().map(|&(s, _)| s).collect()
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The bunny seen from inside its near half (the near plane cuts it), a
    /// one-sided copy (back faces culled), and a floor through the near plane and
    /// far beyond the guard band: the fast path, culling and the clipper all run.
    fn scene(width: u32, height: u32) -> Scene {
        let obj = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/data/stanford-bunny.obj");
        let text = format!(
            r#"
            [image]
            width = {width}
            height = {height}
            samples = 1
            [camera]
            eye = [-0.0168405, 0.110154, 0.06]
            look_at = [-0.0168405, 0.110154, -0.001537]
            fov_y = 80.0
            near = 0.03
            far = 100.0
            [[light]]
            type = "ambient"
            [[object]]
            type = "mesh"
            file = "{obj}"
            [[object]]
            type = "mesh"
            file = "{obj}"
            two_sided = false
            transform = [{{ translate = [0.05, 0.0, 0.0] }}]
            [[object]]
            type = "polygon"
            vertices = [[-1e4, 0.05, -1e4], [1e4, 0.05, -1e4], [1e4, 0.05, 1e4], [-1e4, 0.05, 1e4]]
            "#,
            obj = obj.display()
        );
        Scene::from_toml_str(Path::new("t.toml"), &text).unwrap()
    }

    /// Every strip's active triangles equal what a sorted table of all triangles
    /// gives by the scheduler's rule (bound meets the strip's sample rows and the
    /// region), record for record and in the same order, for several strip
    /// heights, a crop window and a resumed start.
    #[test]
    fn strips_see_the_sorted_tables_triangles() {
        let (w, h) = (160, 120);
        let s = scene(w, h);
        let proj = s.projection(w, h);
        let world = WorldTriangles::from_scene(&s, &proj);
        let table = PrimTable::build(&s, &world, &proj);
        let margin = 2;
        let full = Rect::new(0, 0, i64::from(w), i64::from(h));
        let crop = Rect::new(30, 17, 111, 93);
        let mut checked = 0;
        for (window, strip_h, skip) in [(full, 16, 0), (full, 1, 0), (full, 7, 3), (crop, 5, 0)] {
            let strips: Vec<Rect> = (window.y0..window.y1)
                .step_by(strip_h)
                .map(|y| Rect::new(window.x0, y, window.x1, (y + strip_h as i64).min(window.y1)))
                .skip(skip)
                .collect();
            let region = window.grow(margin);
            let bins = StripBins::build(&s, &world, &proj, &strips, margin, region);
            assert_eq!(bins.culled, table.culled);
            assert_eq!(bins.clipped_count, table.clipped);
            let mut act = BinActivator::new(&bins, &world);
            for (k, st) in strips.iter().enumerate() {
                let (sy0, sy1) = ((st.y0 - margin) as f64, (st.y1 + margin) as f64);
                let want: Vec<ScreenTri> = (table.tris.iter())
                    .filter(|t| {
                        let (x0, y0, x1, y1) = t.bound();
                        y0 < sy1
                            && y1 >= sy0
                            && x1 >= region.x0 as f64
                            && x0 < region.x1 as f64
                            && y1 >= region.y0 as f64
                    })
                    .copied()
                    .collect();
                let got: Vec<ScreenTri> = (act.active_for(k).iter())
                    .map(|&slot| bins.tri(&world, slot))
                    .collect();
                assert_eq!(got, want, "window {window:?}, strip {st:?}");
                checked += got.len();
            }
        }
        assert!(table.clipped > 0 && table.culled > 0, "{table:?}");
        assert!(checked > 10_000, "{checked}");
    }
}
