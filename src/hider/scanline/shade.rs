//! Span-based shading: the visible samples of a tile, batched by material.
//!
//! The scan-line renderer of Foley et al. §15.6 / §16.2 interpolates attributes along
//! each visible span; here each polygon with a visible sample gets its
//! perspective-correct attribute planes once per tile ([`crate::hider::surface`]),
//! and each visible point — a pixel's first sample on a polygon, or every sample —
//! is evaluated from them into the material's shading batch.
//!
//! Gouraud materials (Foley §16.2.4) light the three vertices and interpolate the
//! colour with the same kind of planes.

use glam::Vec3;

use super::span::NONE;
use super::tables::PolyTable;
use crate::hider::surface::{finish_normals, Planes, SurfacePlanes, Wants};
use crate::hider::{
    group_material, opaque_color, runs, shade_group, shading_context, HiderContext, ShadeWork,
};
use crate::shading::{shade, Interpolation, Material, ShadingContext};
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

/// Working storage of [`shade_visible`], reused from tile to tile.
#[derive(Default)]
pub(crate) struct ShadeScratch {
    slot: Vec<u32>,
    planes: Vec<SurfacePlanes>,
    work: ShadeWork,
    groups: Vec<u32>,
}

/// Shades the visible samples `hits` of one tile: groups them by material, gives
/// each polygon its planes on first use and shades each material's points as one
/// batch. Hands each hit's premultiplied colour and opacity to `write`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade_visible(
    ctx: &HiderContext,
    pt: &PolyTable,
    lines: &[f64],
    hits: &mut [PolyHit],
    sc: &mut ShadeScratch,
    stats: &mut Stats,
    mut write: impl FnMut(&PolyHit, Vec3, Vec3),
) {
    if hits.is_empty() {
        return;
    }
    let scene = ctx.scene;
    let ShadeScratch {
        slot,
        planes,
        work,
        groups,
    } = sc;
    // Each polygon's shading group, looked up once (three dependent loads) rather
    // than on every comparison below. A scene of one material needs no lookup.
    groups.clear();
    let single = scene.materials.len() == 1 && !scene.materials[0].object_space();
    if !single {
        groups.resize(pt.len(), NONE);
        for h in hits.iter() {
            let g = &mut groups[h.poly as usize];
            if *g == NONE {
                let tri = &ctx.table.tris[pt.prim[h.poly as usize] as usize];
                *g = shade_group(scene, tri.object);
            }
        }
    }
    let group_of = |h: &PolyHit| {
        if single {
            0
        } else {
            groups[h.poly as usize]
        }
    };
    // Most tiles see one material; sort (stably, keeping span order) only if not.
    let first = group_of(&hits[0]);
    if !single && hits.iter().any(|h| group_of(h) != first) {
        hits.sort_by_key(group_of);
    }
    let sctx = shading_context(ctx);
    // Polygon → slot in `planes` (NONE until first needed).
    slot.clear();
    slot.resize(pt.len(), NONE);
    planes.clear();
    for (group, run) in runs(hits, group_of) {
        let hits = &hits[run];
        let (material, xf) = group_material(scene, group);
        if material.interpolation == Interpolation::Gouraud {
            gouraud(
                ctx, pt, lines, &sctx, material, xf, hits, work, stats, &mut write,
            );
            continue;
        }
        let needs = sctx.needs(material);
        let wants = Wants::of(needs);
        let batch = &mut work.batch;
        batch.begin(needs, hits.len());
        batch.object_to_world = xf;
        for (i, h) in hits.iter().enumerate() {
            let p = h.poly as usize;
            if slot[p] == NONE {
                slot[p] = planes.len() as u32;
                planes.push(SurfacePlanes::new(ctx, pt.prim[p]));
            }
            planes[slot[p] as usize].fill(batch, i, h.x, lines[h.line as usize], &wants);
        }
        finish_normals(batch);
        shade(
            &sctx,
            material,
            batch,
            &mut work.out,
            &mut work.scratch,
            &mut stats.shading,
        );
        for (k, h) in hits.iter().enumerate() {
            write(h, work.out.ci[k], work.out.oi[k]);
        }
        stats.points_shaded += hits.len() as u64;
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
    material: &Material,
    xf: glam::Mat4,
    group: &[PolyHit],
    work: &mut ShadeWork,
    stats: &mut Stats,
    write: &mut impl FnMut(&PolyHit, Vec3, Vec3),
) {
    let mut polys: Vec<u32> = group.iter().map(|h| h.poly).collect();
    polys.sort_unstable();
    polys.dedup();
    let needs = sctx.needs(material);
    let wants = Wants::of(needs);
    work.batch.begin(needs, 3 * polys.len());
    work.batch.object_to_world = xf;
    for (i, &p) in polys.iter().enumerate() {
        let prim = pt.prim[p as usize];
        let tri = &ctx.table.tris[prim as usize];
        let planes = SurfacePlanes::new(ctx, prim);
        for k in 0..3 {
            planes.fill(&mut work.batch, 3 * i + k, tri.x[k], tri.y[k], &wants);
        }
    }
    finish_normals(&mut work.batch);
    shade(
        sctx,
        material,
        &work.batch,
        &mut work.out,
        &mut work.scratch,
        &mut stats.shading,
    );
    stats.points_shaded += work.batch.len() as u64;
    let out = &work.out;
    // Opaque materials interpolate the colour itself (Oi is 1 at every vertex);
    // others the premultiplied colour and the opacity, each perspective-correctly.
    let opaque = material.opaque();
    type Interp = (f64, f64, Planes<1>, Planes<3>, Option<Planes<3>>);
    let colour: Vec<Interp> = polys
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let tri = &ctx.table.tris[pt.prim[p as usize] as usize];
            let q = tri.z.map(|z| 1.0 / f64::from(z));
            let plane = |f: &dyn Fn(usize) -> Vec3| {
                let c = std::array::from_fn(|k| f(k).to_array().map(|v| f64::from(v) * q[k]));
                Planes::new(&tri.x, &tri.y, &c)
            };
            let c = if opaque {
                plane(&|k| opaque_color(out.ci[3 * i + k], out.oi[3 * i + k]))
            } else {
                plane(&|k| out.ci[3 * i + k])
            };
            let o = (!opaque).then(|| plane(&|k| out.oi[3 * i + k]));
            (
                tri.x[0],
                tri.y[0],
                Planes::new(&tri.x, &tri.y, &q.map(|q| [q])),
                c,
                o,
            )
        })
        .collect();
    for h in group {
        let i = polys.binary_search(&h.poly).expect("collected above");
        let (x0, y0, q, c, o) = &colour[i];
        let (x, y) = (h.x, lines[h.line as usize]);
        let (ex, ey) = (x - x0, y - y0);
        let z = 1.0 / q.eval(ex, ey)[0];
        let at = |p: &Planes<3>| Vec3::from_array(p.eval(ex, ey).map(|v| (v * z) as f32));
        write(h, at(c), o.as_ref().map_or(Vec3::ONE, at));
    }
}
