//! Mesh triangles waiting for the strips: binned by the first strip that samples
//! them, with nothing else kept per triangle.
//!
//! The strip scheduler activates a primitive when the scan reaches its y-min and
//! retires it once the scan has passed its y-max (the polygon table and active
//! polygon table of Foley et al. §15.6, Fig. 15.39). A table of every projected
//! triangle for the whole render (`screen::ScreenTri`: raster and camera
//! coordinates, 112 B) plus a y-ordered copy of its bounds held ~150 B per
//! triangle, 1 GB above the geometry for a 5.6 M-triangle mesh. What the whole
//! render keeps here is, per triangle, its slot in the bin of its first strip
//! (4 B) and how many strips further it reaches (1 B). The vertices are projected
//! once while the bins are built (for the bounds, the culling and the order
//! within a bin) and again by each strip for its active triangles only
//! ([`StripBins::tri`]), by the same f64 arithmetic, so the records are bit for bit
//! what a table of all triangles held.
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
//!
//! The bins themselves ([`Bins`]) name slots of any kind: the Reyes hider bins
//! its source primitives in them too (`hider::reyes`), by its own strip test.

use crate::camera::Projection;
use crate::film::Rect;
use crate::scene::{Scene, Shape};
use crate::screen::{back_sign, mesh_key, y_order_key, PrimTable, ScreenTri, WorldTriangles};

/// The scene's mesh triangles, binned by strip.
#[derive(Debug, Default)]
pub struct StripBins {
    /// Per object: its first triangle slot.
    tri_base: Vec<u32>,
    /// Slots below this are mesh triangles; slot `mesh_slots + i` is
    /// `clipped.tris[i]`.
    mesh_slots: u32,
    clipped: PrimTable,
    bins: Bins,
    /// Triangles dropped entirely (outside near/far, degenerate or back-facing).
    pub culled: u64,
    /// Triangles that went through the clipper.
    pub clipped_count: u64,
}

/// Slots (primitives named by a `u32`) binned by the first strip that samples
/// them, with how far down each reaches: 5 B per slot. The scan-line hider's mesh
/// triangles ([`StripBins`]) and the Reyes hider's source primitives
/// (`hider::reyes`) are activated strip by strip from these ([`BinActivator`]).
#[derive(Debug, Default)]
pub struct Bins {
    /// Bin k is `order[start[k]..start[k + 1]]`.
    order: Vec<u32>,
    start: Vec<usize>,
    /// Per entry of `order`: the strips after its first that the slot reaches
    /// (its last strip less its first), [`SPAN_FAR`] for those that reach
    /// further, whose last strip is in `far`.
    span: Vec<u8>,
    far: std::collections::HashMap<usize, u32>,
}

/// `Bins::span` of a slot reaching [`SPAN_FAR`] strips or more past its first
/// (a triangle taller than ~4000 rows at 16-row strips).
const SPAN_FAR: u8 = u8::MAX;

impl Bins {
    /// Bins the slots over `strips` strips. `pass(counting, f)` must call
    /// `f(slot, first, last)` for every slot some strip samples, with the first
    /// and last strip it reaches (`first ≤ last < strips`), the same calls each
    /// time: it runs twice, to count (`counting`) and to fill, rather than keep
    /// a strip number per slot. Each bin is then ordered by `key(slot)`, which
    /// must be unique to the slot (ties would leave the order to the sort).
    pub fn build<K: Ord>(
        strips: usize,
        mut pass: impl FnMut(bool, &mut dyn FnMut(u32, usize, usize)),
        mut key: impl FnMut(u32) -> K,
    ) -> Bins {
        let mut count = vec![0usize; strips + 1];
        pass(true, &mut |_, first, _| count[first + 1] += 1);
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let n = count[strips];
        let (mut order, mut last) = (vec![0u32; n], vec![0u32; n]);
        pass(false, &mut |slot, first, l| {
            order[fill[first]] = slot;
            last[fill[first]] = l as u32;
            fill[first] += 1;
        });
        let mut keyed: Vec<(K, u32, u32)> = Vec::new();
        let mut span = vec![0u8; n];
        let mut far = std::collections::HashMap::new();
        for k in 0..strips {
            let (a, b) = (count[k], count[k + 1]);
            keyed.clear();
            keyed.extend((a..b).map(|j| (key(order[j]), order[j], last[j])));
            keyed.sort_unstable_by(|x, y| x.0.cmp(&y.0));
            for (j, (_, s, l)) in (a..b).zip(keyed.drain(..)) {
                order[j] = s;
                let reach = l as usize - k;
                span[j] = reach.min(usize::from(SPAN_FAR)) as u8;
                if reach >= usize::from(SPAN_FAR) {
                    far.insert(j, l);
                }
            }
        }
        Bins {
            order,
            start: count,
            span,
            far,
        }
    }

    /// The last strip of entry `j` of `order` (in bin `k`).
    fn last_of(&self, j: usize, k: usize) -> usize {
        match self.span[j] {
            SPAN_FAR => self.far[&j] as usize,
            s => k + usize::from(s),
        }
    }
}

/// Per vertex of every mesh object, in scene order, while the bins are built:
/// raster x and y (f64, what the exact edge tests read), and whether the vertex
/// is inside [near, far] and the guard band (triangles of such vertices need no
/// clipping).
#[derive(Default)]
struct Projected {
    x: Vec<f64>,
    y: Vec<f64>,
    simple: Vec<bool>,
    /// Per object, its first vertex.
    base: Vec<usize>,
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
        let mut bins = StripBins::default();
        let sy0: Vec<f64> = strips.iter().map(|s| (s.y0 - margin) as f64).collect();
        let sy1: Vec<f64> = strips.iter().map(|s| (s.y1 + margin) as f64).collect();
        let m = proj.stored_to_camera;
        let (near, far) = (f64::from(proj.near), f64::from(proj.far));
        let mut pv = Projected::default();
        let mut slots = 0u32;
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            bins.tri_base.push(slots);
            pv.base.push(pv.x.len());
            if matches!(obj.shape, Shape::Patches(_)) {
                continue;
            }
            let n = mesh.positions.len();
            pv.x.reserve(n);
            pv.y.reserve(n);
            pv.simple.reserve(n);
            for p in &mesh.positions {
                let q = m.transform_point3(p.as_dvec3());
                let d = -q.z;
                let r = proj.camera_to_raster_f64(q);
                pv.x.push(r.0);
                pv.y.push(r.1);
                pv.simple
                    .push(d >= near && d <= far && !proj.beyond_guard_band(r));
            }
            let vb = pv.base[oi];
            for (ti, t) in mesh.indices.iter().enumerate() {
                if !t.iter().all(|&i| pv.simple[vb + i as usize]) {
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
            // (A NaN y0 is never below a strip's rows: no strip samples it.)
            let k = sy1.partition_point(|&s1| y0 >= s1 || y0.is_nan());
            (k < sy1.len() && y1 >= sy0[k]).then_some(k)
        };
        // The last strip whose rows the bound still reaches (y1 >= sy0).
        let last_strip = |b: [f64; 4]| sy0.partition_point(|&s0| s0 <= b[3]) - 1;
        let mut culled = 0u64;
        let built = &bins;
        let b = Bins::build(
            strips.len(),
            |counting, f| {
                built.for_each_bound(scene, world, proj, &pv, |slot, b| match b {
                    Ok(b) => {
                        if let Some(k) = first_strip(b) {
                            f(slot, k, last_strip(b));
                        }
                    }
                    Err(NoBound::Culled) => culled += u64::from(counting),
                    Err(NoBound::Clipped) => {}
                })
            },
            // Each bin by (y-min, key, slot): keys are unique to a source
            // triangle, and a clipped triangle's pieces follow each other in slot
            // order.
            |s| {
                let (y0, key) = built.y_min_and_key(&pv, world, s);
                (y_order_key(y0), key, s)
            },
        );
        bins.culled += culled;
        bins.bins = b;
        bins
    }

    /// The bins the triangle slots are activated from.
    pub fn bins(&self) -> &Bins {
        &self.bins
    }

    /// The y-min and tie key of the triangle in `slot`, while building.
    fn y_min_and_key(&self, pv: &Projected, world: &WorldTriangles, slot: u32) -> (f64, u64) {
        if slot >= self.mesh_slots {
            let t = &self.clipped.tris[(slot - self.mesh_slots) as usize];
            return (t.bound().1, t.key);
        }
        let (o, ti) = self.object_of(slot);
        let vb = pv.base[o];
        let y = world.meshes[o].indices[ti as usize].map(|i| pv.y[vb + i as usize]);
        (y[0].min(y[1]).min(y[2]), mesh_key(o as u32, ti))
    }

    /// The object of a mesh triangle's slot, and the triangle's index in it: the
    /// last object starting at or before the slot (objects without triangles
    /// share their successor's start).
    fn object_of(&self, slot: u32) -> (usize, u32) {
        let o = self.tri_base.partition_point(|&b| b <= slot) - 1;
        (o, slot - self.tri_base[o])
    }

    /// Calls `f(slot, bound)` for every triangle slot, in slot order: mesh
    /// triangles on the fast path with their raster bound (x0, y0, x1, y1) or why
    /// they have none, then the clipper's pieces with theirs.
    fn for_each_bound(
        &self,
        scene: &Scene,
        world: &WorldTriangles,
        proj: &Projection,
        pv: &Projected,
        mut f: impl FnMut(u32, Result<[f64; 4], NoBound>),
    ) {
        let mut slot = 0u32;
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            if matches!(obj.shape, Shape::Patches(_)) {
                continue;
            }
            let vb = pv.base[oi];
            let back = back_sign(proj, obj.two_sided);
            for t in &mesh.indices {
                let v = t.map(|i| vb + i as usize);
                let b = if v.iter().all(|&i| pv.simple[i]) {
                    fast_bound(pv, v, back)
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

    /// The triangle in `slot` as a table record, bit for bit what
    /// `PrimTable::build` makes of it: its vertices projected through `proj` as
    /// the build projected them.
    pub fn tri(&self, world: &WorldTriangles, proj: &Projection, slot: u32) -> ScreenTri {
        if slot >= self.mesh_slots {
            return self.clipped.tris[(slot - self.mesh_slots) as usize];
        }
        let (o, ti) = self.object_of(slot);
        let mesh = &world.meshes[o];
        let m = proj.stored_to_camera;
        let (mut x, mut y, mut z) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for (k, &i) in mesh.indices[ti as usize].iter().enumerate() {
            let q = m.transform_point3(mesh.positions[i as usize].as_dvec3());
            (x[k], y[k]) = proj.camera_to_raster_f64(q);
            z[k] = (-q.z) as f32;
        }
        let o = o as u32;
        ScreenTri {
            x,
            y,
            z,
            bary: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            object: o,
            tri: ti,
            key: mesh_key(o, ti),
        }
    }
}

/// The raster bound of the triangle on vertices `v`, or `Culled` when
/// `PrimTable` would cull it: zero or non-finite raster area, or a back face
/// (`back`: the sign of a back face's area, 0 when none is culled).
fn fast_bound(pv: &Projected, v: [usize; 3], back: f64) -> Result<[f64; 4], NoBound> {
    let x = v.map(|i| pv.x[i]);
    let y = v.map(|i| pv.y[i]);
    let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
    if area2 == 0.0 || !area2.is_finite() || area2 * back > 0.0 {
        return Err(NoBound::Culled);
    }
    let (x0, x1) = (x[0].min(x[1]).min(x[2]), x[0].max(x[1]).max(x[2]));
    let (y0, y1) = (y[0].min(y[1]).min(y[2]), y[0].max(y[1]).max(y[2]));
    Ok([x0, y0, x1, y1])
}

/// The active slots strip by strip: a strip's bin joins the slots kept from the
/// strip above, which leave once the strip's rows have passed their last strip.
pub struct BinActivator<'a> {
    bins: &'a Bins,
    next: usize,
    /// Active slots with their last strip.
    active: Vec<(u32, usize)>,
}

impl<'a> BinActivator<'a> {
    pub fn new(bins: &'a Bins) -> Self {
        BinActivator {
            bins,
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
        // A triangle reaches strip k's rows iff its y-max >= the rows' first:
        // for every k up to its last strip, as sy0 grows with k.
        self.active.retain(|&(_, last)| last >= k);
        let b = self.bins;
        let bin = b.start[k]..b.start[k + 1];
        self.active
            .extend(bin.map(|j| (b.order[j], b.last_of(j, k))));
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
        for (w, h, far) in [(160, 120, false), (40, 600, true)] {
            check_strips(w, h, far);
        }
    }

    fn check_strips(w: u32, h: u32, far: bool) {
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
            // Triangles reaching more than 255 strips past their first (the
            // floor, in 1-row strips of a 600-row image) are kept aside.
            assert_eq!(!bins.bins.far.is_empty(), far && strip_h == 1, "{w}×{h}");
            assert_eq!(bins.culled, table.culled);
            assert_eq!(bins.clipped_count, table.clipped);
            let mut act = BinActivator::new(bins.bins());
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
                    .map(|&slot| bins.tri(&world, &proj, slot))
                    .collect();
                assert_eq!(got, want, "window {window:?}, strip {st:?}");
                checked += got.len();
            }
        }
        assert!(table.clipped > 0 && table.culled > 0, "{w}×{h}");
        assert!(checked > 10_000, "{checked}");
    }
}
