//! Hiders: visible-surface algorithms that turn primitives into samples.
//!
//! A hider is given one tile of pixels (plus the filter margin) and the primitives
//! the strip scheduler found active there, and fills a [`SampleBuffer`] with the
//! colour, alpha and depth of each sample. Hiders resolve visibility first and shade
//! only what is visible, through [`crate::shading::shade`], in batches.

pub mod depth;
pub mod reference;
pub mod reyes;
pub mod scanline;
pub(crate) mod surface;
pub(crate) mod transparency;

use glam::{Mat4, Vec2, Vec3};

use crate::camera::Projection;
use std::time::Instant;

use crate::film::{empty_pixel, filter_tile, filter_tile_live, live_columns, Rect, SampleBuffer};
use crate::filter::Filter;
use crate::raster::TriSetup;
use crate::sampler::SamplePattern;
use crate::scene::Scene;
use crate::screen::{PrimTable, ScreenTri, WorldTriangles};
use crate::shading::{
    shade, Interpolation, Material, ShadeOut, ShadeScratch, ShadingBatch, ShadingContext,
};
use crate::sink::{repeat_head, StripEncoder};
use crate::stats::Stats;
use surface::{SurfacePlanes, Wants};

/// Everything read-only a hider needs during a render.
pub struct HiderContext<'a> {
    pub scene: &'a Scene,
    pub world: &'a WorldTriangles<'a>,
    pub table: &'a PrimTable,
    pub projection: &'a Projection,
    /// Whether the output uses depth. When false a hider need not write
    /// `SampleBuffer::depth` for samples whose visibility it settles otherwise
    /// (the pixels' `z` is then unspecified).
    pub needs_depth: bool,
    /// What the lights' shadow lookups read (the render's shadow maps and BVH).
    pub shadows: Option<&'a dyn crate::shading::shadow::ShadowSource>,
    /// Per object, whether its material may be semi-transparent (Oi < 1); empty
    /// when every material is opaque (the hiders then do nothing more than before).
    pub transparent: &'a [bool],
}

/// Per object of `scene`, whether its material may be semi-transparent; empty
/// when none is.
pub fn transparent_objects(scene: &Scene) -> Vec<bool> {
    let t: Vec<bool> = scene
        .objects
        .iter()
        .map(|o| !scene.materials[o.material].opaque())
        .collect();
    if t.iter().any(|&x| x) {
        t
    } else {
        Vec::new()
    }
}

/// A visible-surface algorithm.
pub trait Hider: Sync {
    /// Width of the tiles a strip is cut into for this hider. Tiles bound the
    /// per-sample memory; the result does not depend on it.
    fn tile_width(&self, scene: &Scene) -> u32 {
        scene.render.bucket()
    }

    /// Whether the hider finds its samples' positions itself, through
    /// `SampleBuffer::ensure_pixel_offsets`, for the pixels it actually visits (the
    /// default tile loop then leaves the other offsets uncomputed, and the filter
    /// skips the pixels that only clear samples reach). Such a hider gets a lazily
    /// reset buffer and must mark
    /// every pixel it writes (`ensure_pixel_offsets` does; otherwise
    /// `SampleBuffer::touch`): unmarked pixels are taken to be empty. With the
    /// default (false) the buffer is reset in full and every pixel counts as written.
    fn lazy_offsets(&self) -> bool {
        false
    }

    /// Primitives of the hider's own, binned by strip: then `render_strip` gets the
    /// ones active in its strip (slots of these bins) instead of table indices.
    /// The Reyes hider names its source primitives so (`reyes::ReyesHider`).
    fn bins(&self) -> Option<&crate::strip_bins::Bins> {
        None
    }

    /// Renders one strip: fills every pixel of `out.rect` from the primitives the
    /// strip scheduler found active (indices into `ctx.table.tris`, in table order;
    /// or the active slots of [`Hider::bins`], for a hider that has them).
    ///
    /// The default cuts the strip into tiles of [`Hider::tile_width`] columns, bins
    /// the primitives into them, resolves each tile (plus the filter margin) with
    /// [`Hider::render_tile`] and filters it. A hider with state that flows from
    /// bucket to bucket along the strip (Reyes' forwarding of split primitives)
    /// overrides this instead.
    fn render_strip(
        &self,
        ctx: &HiderContext,
        frame: &Frame,
        active: &[u32],
        out: &mut StripPixels,
        stats: &mut Stats,
    ) {
        let rect = out.rect;
        let m = frame.filter.margin();
        let w = rect.width();
        let tile_size = self.tile_width(ctx.scene);
        let tile_rects = tiles(rect, tile_size);
        // Bin the active primitives into the tiles their bound (plus margin) meets.
        let ts = i64::from(tile_size.max(1));
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); tile_rects.len()];
        for &pi in active {
            let (x0, _, x1, _) = ctx.table.tris[pi as usize].bound();
            let lo = (crate::raster::pixel_of(x0) - m - rect.x0).max(0) / ts;
            let hi = (crate::raster::pixel_of(x1) + m - rect.x0)
                .min(w as i64 - 1)
                .div_euclid(ts);
            for b in lo..=hi {
                bins[b as usize].push(pi);
            }
        }
        let bg = ctx.scene.image.background;
        let lazy = self.lazy_offsets();
        thread_local! {
            // One sample buffer per worker thread, reused by every tile it renders.
            static SAMPLES: std::cell::RefCell<Option<SampleBuffer>> = const { std::cell::RefCell::new(None) };
        }
        SAMPLES.with(|cell| {
            let mut cell = cell.borrow_mut();
            for (tile, prims) in tile_rects.iter().zip(&bins) {
                stats.tiles += 1;
                let samples =
                    cell.get_or_insert_with(|| SampleBuffer::new(tile.grow(m), frame.pattern, bg));
                if lazy {
                    samples.reset_lazy(tile.grow(m), frame.pattern, bg);
                } else {
                    samples.reset(tile.grow(m), frame.pattern, bg);
                }
                self.render_tile(ctx, prims, samples, stats);
                let tf = Instant::now();
                out.commit(frame.filter, samples, *tile);
                stats.t_filter += tf.elapsed();
            }
        });
    }

    /// Resolves the samples of `samples.rect` from the primitives `prims` (indices
    /// into `ctx.table.tris`, in table order) and shades the visible ones.
    fn render_tile(
        &self,
        ctx: &HiderContext,
        prims: &[u32],
        samples: &mut SampleBuffer,
        stats: &mut Stats,
    );
}

/// The sampling and reconstruction settings of a render.
pub struct Frame<'a> {
    pub filter: &'a Filter,
    pub pattern: &'a SamplePattern,
}

/// The finished pixels of one strip, filled in by [`Hider::render_strip`]:
/// linear RGBA and nearest depth, row-major over `rect`.
pub struct StripPixels {
    pub rect: Rect,
    /// The strip's pixels, row-major over `rect` — unless the sink encodes, in which
    /// case these are a tile-sized scratch and the pixels live in `encoded`.
    pub rgba: Vec<[f32; 4]>,
    pub z: Vec<f32>,
    pub encoder: Option<StripEncoder>,
    pub encoded: Vec<u8>,
}

impl StripPixels {
    /// Storage for the strip `rect`: full-size floats, or, with an encoder, the
    /// encoded bytes plus a scratch for one tile.
    pub fn new(rect: Rect, encoder: Option<StripEncoder>) -> Self {
        let n = rect.width() * rect.height();
        match encoder {
            None => StripPixels {
                rect,
                rgba: vec![[0.0; 4]; n],
                z: vec![f32::INFINITY; n],
                encoder: None,
                encoded: Vec::new(),
            },
            Some(e) => {
                let len = n * e.bytes_per_pixel;
                // `commit` writes every byte: a recycled buffer needs no zeroing.
                let encoded = match &e.buffers {
                    Some(pool) => pool.take_len(len),
                    None => vec![0; len],
                };
                StripPixels {
                    rect,
                    rgba: Vec::new(),
                    z: Vec::new(),
                    encoded,
                    encoder: Some(e),
                }
            }
        }
    }

    /// Filters the pixels of `tile` (a part of the strip) from `samples` and stores
    /// them: straight into the strip's floats, or through the encoder into its bytes.
    pub fn commit(&mut self, filter: &Filter, samples: &SampleBuffer, tile: Rect) {
        let rect = self.rect;
        let Some(enc) = &self.encoder else {
            filter_tile(
                filter,
                samples,
                tile,
                (rect.x0, rect.y0),
                rect.width(),
                &mut self.rgba,
                &mut self.z,
            );
            return;
        };
        let (tw, th) = (tile.width(), tile.height());
        // The filter writes every live pixel of the tile: only the length matters.
        self.rgba.resize(tw * th, [0.0; 4]);
        self.z.resize(tw * th, f32::INFINITY);
        filter_tile_live(
            filter,
            samples,
            tile,
            (tile.x0, tile.y0),
            tw,
            &mut self.rgba,
            &mut self.z,
            enc.uses_depth,
        );
        let bpp = enc.bytes_per_pixel;
        let w = rect.width();
        if let Some(at) = &enc.encode_at {
            // Every pixel encodes by its position: the empty ones too.
            let empty = empty_pixel(samples);
            for r in 0..th {
                let y = tile.y0 + r as i64;
                let (lo, hi) = live_columns(filter, samples, tile, y);
                let row = &mut self.rgba[r * tw..(r + 1) * tw];
                row[..lo].fill(empty);
                row[hi..].fill(empty);
                let start = ((y - rect.y0) as usize * w + (tile.x0 - rect.x0) as usize) * bpp;
                at(row, &mut self.encoded[start..start + tw * bpp], tile.x0, y);
            }
            return;
        }
        // Pixels that saw nothing (most of a typical tile) all encode alike: encode
        // one and repeat its bytes, without filtering or encoding each.
        let mut empty = vec![0u8; bpp];
        (enc.encode)(&[empty_pixel(samples)], &[f32::INFINITY], &mut empty);
        for r in 0..th {
            let row = (tile.y0 - rect.y0) as usize + r;
            let start = (row * w + (tile.x0 - rect.x0) as usize) * bpp;
            let out = &mut self.encoded[start..start + tw * bpp];
            let (lo, hi) = live_columns(filter, samples, tile, tile.y0 + r as i64);
            (enc.encode)(
                &self.rgba[r * tw + lo..r * tw + hi],
                &self.z[r * tw + lo..r * tw + hi],
                &mut out[lo * bpp..hi * bpp],
            );
            let (left, rest) = out.split_at_mut(lo * bpp);
            for run in [left, &mut rest[(hi - lo) * bpp..]] {
                if !run.is_empty() {
                    run[..bpp].copy_from_slice(&empty);
                    repeat_head(run, bpp);
                }
            }
        }
    }
}

/// A visible sample waiting to be shaded: buffer index, primitive, position.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub sample: u32,
    pub prim: u32,
}

/// The shading context of a render: the scene's lights and atmosphere, the eye, and
/// RenderMan's camera space (left-handed, z forward: our camera space with z
/// negated). Displacement is applied as bump mapping except by the Reyes hider,
/// which moves its micropolygons.
pub fn shading_context<'a>(ctx: &HiderContext<'a>) -> ShadingContext<'a> {
    let s = ctx.scene;
    ShadingContext {
        lights: &s.lights,
        atmosphere: s.atmosphere.as_deref(),
        eye: ctx.projection.eye,
        origin: ctx.projection.origin.as_vec3(),
        world_to_camera: Mat4::from_scale(Vec3::new(1.0, 1.0, -1.0))
            * ctx.projection.world_to_camera,
        bump_displacement: s.render.hider != crate::scene::HiderKind::Reyes,
        shadows: ctx.shadows,
    }
}

/// The batch a visible point of `object` is shaded in: its material's — or, for a
/// material whose shaders read "object" space, its own (one object per batch, so
/// the batch has one object transform). Numbered below `materials.len()` for
/// materials, above for objects.
#[inline]
pub(crate) fn shade_group(scene: &Scene, object: u32) -> u32 {
    let m = scene.objects[object as usize].material;
    if scene.materials[m].object_space() {
        (scene.materials.len() + object as usize) as u32
    } else {
        m as u32
    }
}

/// The material and object transform of a shading group.
pub(crate) fn group_material(scene: &Scene, g: u32) -> (&Material, Mat4) {
    let nm = scene.materials.len();
    if (g as usize) < nm {
        (&scene.materials[g as usize], Mat4::IDENTITY)
    } else {
        let o = &scene.objects[g as usize - nm];
        (&scene.materials[o.material], o.transform)
    }
}

/// The colour a hider that draws every surface opaque stores for a shaded point:
/// Ci with the premultiplication by Oi undone.
#[inline]
pub(crate) fn opaque_color(ci: Vec3, oi: Vec3) -> Vec3 {
    if oi == Vec3::ONE {
        return ci;
    }
    Vec3::select(oi.cmpgt(Vec3::ZERO), ci / oi, Vec3::ZERO)
}

/// Per-thread working storage for shading batches.
#[derive(Default)]
pub(crate) struct ShadeWork {
    pub batch: ShadingBatch,
    pub out: ShadeOut,
    pub scratch: ShadeScratch,
    /// A direct-mapped cache of triangles' planes, by table index.
    planes: Vec<(u32, Option<SurfacePlanes>)>,
}

thread_local! {
    static SHADE_WORK: std::cell::RefCell<ShadeWork> = std::cell::RefCell::new(ShadeWork::default());
}

/// Shades visible samples: evaluates the source triangle's attributes
/// perspective-correctly at each sample ([`surface::SurfacePlanes`]), groups the
/// points by material and shades each group as one batch. Writes colour and alpha
/// into `samples` (the surfaces taken as opaque).
pub fn shade_hits(
    ctx: &HiderContext,
    hits: &mut [Hit],
    samples: &mut SampleBuffer,
    stats: &mut Stats,
) {
    let mut out = Vec::new();
    shade_points(ctx, hits, samples, stats, |h, ci, oi| {
        out.push((h.sample, opaque_color(ci, oi)));
    });
    for (k, c) in out {
        samples.color[k as usize] = c;
        samples.alpha[k as usize] = 1.0;
    }
}

/// Shades the points `hits` (at their samples' positions in `samples`), handing
/// each one's premultiplied colour and opacity to `write`. Hits are grouped by
/// material (reordering `hits`) and each group shaded as one batch.
///
/// Materials with [`Interpolation::Gouraud`] are lit at the three vertices of each
/// visible triangle (one batch per material) and the colours interpolated
/// perspective-correctly at the samples (Foley §16.2.4).
pub(crate) fn shade_points(
    ctx: &HiderContext,
    hits: &mut [Hit],
    samples: &SampleBuffer,
    stats: &mut Stats,
    mut write: impl FnMut(&Hit, Vec3, Vec3),
) {
    if hits.is_empty() {
        return;
    }
    let scene = ctx.scene;
    // Group by shading group (stable: within a group the hits keep their sample
    // order, in which neighbouring hits mostly share a triangle). Most tiles see one
    // material, and then nothing is sorted — a full sort cost as much as shading.
    let group_of = |h: &Hit| shade_group(scene, ctx.table.tris[h.prim as usize].object);
    let first = group_of(&hits[0]);
    if hits.iter().any(|h| group_of(h) != first) {
        hits.sort_by_cached_key(group_of);
    }
    let sctx = shading_context(ctx);
    SHADE_WORK.with(|w| {
        let w = &mut *w.borrow_mut();
        for (group, run) in runs(hits, group_of) {
            let (material, xf) = group_material(scene, group);
            let needs = sctx.needs(material);
            let wants = Wants::of(needs);
            let group = &hits[run];
            if material.interpolation == Interpolation::Gouraud {
                let mut prims: Vec<u32> = group.iter().map(|h| h.prim).collect();
                prims.sort_unstable();
                prims.dedup();
                w.batch.begin(needs, 3 * prims.len());
                w.batch.object_to_world = xf;
                for (i, &pi) in prims.iter().enumerate() {
                    let tri = &ctx.table.tris[pi as usize];
                    let planes = SurfacePlanes::new(ctx, pi);
                    for k in 0..3 {
                        planes.fill(&mut w.batch, 3 * i + k, tri.x[k], tri.y[k], &wants);
                    }
                }
                surface::finish_normals(&mut w.batch);
                if wants.any_uv() {
                    stats.st_points += w.batch.len() as u64;
                }
                shade(
                    &sctx,
                    material,
                    &w.batch,
                    &mut w.out,
                    &mut w.scratch,
                    &mut stats.shading,
                );
                stats.points_shaded += w.batch.len() as u64;
                let opaque = material.opaque();
                let mut cached: Option<(u32, TriSetup, usize)> = None;
                for h in group {
                    let (setup, slot) = match cached {
                        Some((p, s, slot)) if p == h.prim => (s, slot),
                        _ => {
                            let tri = &ctx.table.tris[h.prim as usize];
                            let s = TriSetup::new(&tri.x, &tri.y, &tri.z)
                                .expect("visible triangles have area");
                            let slot = prims.binary_search(&h.prim).expect("collected above");
                            cached = Some((h.prim, s, slot));
                            (s, slot)
                        }
                    };
                    let (x, y) = samples.position(h.sample as usize);
                    let b = setup.perspective_bary(x, y);
                    let (ci, oi) = (&w.out.ci[3 * slot..], &w.out.oi[3 * slot..]);
                    let v = |a: [Vec3; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                    if opaque {
                        // The colour itself interpolated (Oi is 1 at every vertex).
                        let c = std::array::from_fn(|k| opaque_color(ci[k], oi[k]));
                        write(h, v(c), Vec3::ONE);
                    } else {
                        write(h, v([ci[0], ci[1], ci[2]]), v([oi[0], oi[1], oi[2]]));
                    }
                }
                continue;
            }
            w.batch.begin(needs, group.len());
            w.batch.object_to_world = xf;
            // Hits in sample order revisit the few triangles of the last pixels over
            // and over: their planes are cached (the table is the strip's own, so
            // the cache starts empty for each call).
            w.planes.clear();
            w.planes.resize_with(64, || (u32::MAX, None));
            for (i, h) in group.iter().enumerate() {
                let slot = &mut w.planes[(h.prim & 63) as usize];
                if slot.0 != h.prim || slot.1.is_none() {
                    *slot = (h.prim, Some(SurfacePlanes::new(ctx, h.prim)));
                }
                let (x, y) = samples.position(h.sample as usize);
                let pl = slot.1.as_ref().expect("set above");
                pl.fill(&mut w.batch, i, x, y, &wants);
            }
            surface::finish_normals(&mut w.batch);
            if wants.any_uv() {
                stats.st_points += w.batch.len() as u64;
            }
            shade(
                &sctx,
                material,
                &w.batch,
                &mut w.out,
                &mut w.scratch,
                &mut stats.shading,
            );
            for (k, h) in group.iter().enumerate() {
                write(h, w.out.ci[k], w.out.oi[k]);
            }
            stats.points_shaded += group.len() as u64;
        }
    });
}

/// The maximal runs of consecutive `items` with equal `key`, as (key, index range):
/// the per-material batches of a hit list grouped by material.
pub(crate) fn runs<'a, T, K: PartialEq + Copy>(
    items: &'a [T],
    key: impl Fn(&T) -> K + 'a,
) -> impl Iterator<Item = (K, std::ops::Range<usize>)> + 'a {
    let mut start = 0;
    std::iter::from_fn(move || {
        let first = items.get(start)?;
        let k = key(first);
        let end = start + items[start..].iter().take_while(|t| key(t) == k).count();
        let r = start..end;
        start = end;
        Some((k, r))
    })
}

/// The source-triangle attributes of a point, before normalisation: what both the
/// attribute planes of the triangle hiders ([`surface::SurfacePlanes`])
/// interpolate.
pub(crate) struct RawPoint {
    pub p: Vec3,
    /// Interpolated vertex normal (unnormalised), if the mesh has normals.
    pub n: Option<Vec3>,
    /// The source triangle's geometric normal (unnormalised).
    pub ng: Vec3,
    pub uv: Vec2,
}

#[inline]
pub(crate) fn raw_point(ctx: &HiderContext, tri: &ScreenTri, w: [f32; 3]) -> RawPoint {
    let mesh = &ctx.world.meshes[tri.object as usize];
    let idx = mesh.indices[tri.tri as usize].map(|i| i as usize);
    let pv = idx.map(|i| mesh.positions[i]);
    let p = pv[0] * w[0] + pv[1] * w[1] + pv[2] * w[2];
    let ng = (pv[1] - pv[0]).cross(pv[2] - pv[0]);
    let n = mesh
        .normals
        .as_ref()
        .map(|ns| ns[idx[0]] * w[0] + ns[idx[1]] * w[1] + ns[idx[2]] * w[2]);
    let uv = match &mesh.uvs {
        Some(uv) => uv[idx[0]] * w[0] + uv[idx[1]] * w[1] + uv[idx[2]] * w[2],
        None => Vec2::new(w[1], w[2]),
    };
    RawPoint { p, n, ng, uv }
}

/// Tiles of `width` columns covering the strip `rect` (the last one clipped); each
/// spans the strip's full height.
pub fn tiles(rect: Rect, width: u32) -> Vec<Rect> {
    let s = i64::from(width.max(1));
    (rect.x0..rect.x1)
        .step_by(s as usize)
        .map(|x| Rect {
            x0: x,
            y0: rect.y0,
            x1: (x + s).min(rect.x1),
            y1: rect.y1,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::FilterKind;
    use std::sync::Arc;

    /// An encoder that writes each pixel's RGBA and z bits: any difference in what
    /// the strip receives shows.
    fn bits_encoder() -> StripEncoder {
        StripEncoder {
            encode_at: None,
            bytes_per_pixel: 20,
            uses_depth: true,
            finish: None,
            buffers: None,
            encode: Arc::new(|rgba: &[[f32; 4]], z: &[f32], out: &mut [u8]| {
                for ((p, z), o) in rgba.iter().zip(z).zip(out.chunks_exact_mut(20)) {
                    for (c, v) in p.iter().chain([z]).enumerate() {
                        o[4 * c..4 * c + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
            }),
        }
    }

    #[test]
    fn empty_runs_are_encoded_as_the_empty_pixel_repeated() {
        let p = SamplePattern::new(4, 5);
        let bg = Vec3::new(0.2, 0.4, 0.6);
        let strip = Rect::new(0, 0, 30, 3);
        let tile = Rect { x1: 20, ..strip };
        let f = Filter::new(FilterKind::Box, 1.0);
        let mut s = SampleBuffer::new(tile, &p, bg);
        s.reset_lazy(tile, &p, bg);
        for (row, col, v) in [(0, 4, 0.3), (0, 11, 0.8), (2, 19, 0.5)] {
            s.touch(row, col);
            let k = (row * tile.width() + col) * 4;
            for i in k..k + 3 {
                s.color[i] = Vec3::splat(v);
                s.alpha[i] = 1.0;
                s.depth[i] = 1.0 + v;
            }
        }
        let enc = bits_encoder();
        let mut out = StripPixels::new(strip, Some(enc.clone()));
        out.commit(&f, &s, tile);
        // The same tile filtered in full and encoded pixel by pixel.
        let n = tile.width() * tile.height();
        let (mut rgba, mut z) = (vec![[0.0; 4]; n], vec![0.0; n]);
        filter_tile(&f, &s, tile, (0, 0), tile.width(), &mut rgba, &mut z);
        for row in 0..tile.height() {
            let mut want = vec![0u8; tile.width() * 20];
            let px = row * tile.width()..(row + 1) * tile.width();
            (enc.encode)(&rgba[px.clone()], &z[px], &mut want);
            let at = row * strip.width() * 20;
            assert_eq!(out.encoded[at..at + want.len()], want[..], "row {row}");
        }
    }
}
