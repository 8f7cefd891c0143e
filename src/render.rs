//! The strip scheduler: from a [`Scene`] to finished strips delivered in order.
//!
//! ```text
//!  Scene ──project──▶ StripBins (vertices projected, triangles binned by strip)
//!                        │  activate when the strip reaches a primitive,
//!                        ▼  retire it once the strip has passed (Foley Fig. 15.39)
//!  for each strip ─▶ active list ─▶ PrimTable ─▶ tiles ─▶ hider (samples) ─▶ filter
//!                                                           ─▶ Strip ─▶ Sink
//! ```
//!
//! Strips are rendered in parallel on a rayon pool but handed to the sink strictly
//! top to bottom by the calling thread. With one thread there is no pool: each strip
//! is rendered and written in turn on the calling thread, so a one-thread run really
//! uses one core (the writer's compression is not done on the side). At most
//! `threads + 1` strips are in flight, so memory is bounded by
//! the strip size, never by the image size. Every pixel is a pure function of the
//! scene, so the output is bit-identical for any thread count, strip height or tile
//! size.

use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::film::{Rect, Strip};
use crate::filter::Filter;
use crate::hider::{
    reference::ReferenceHider, reyes::ReyesHider, scanline::ScanlineHider, Frame, Hider,
    HiderContext, StripPixels,
};
use crate::sampler::SamplePattern;
use crate::scene::{HiderKind, Scene};
use crate::screen::{PatchTable, StripPrims, WorldTriangles};
use crate::shading::shadow::ShadowSource;
use crate::shadows::RenderShadows;
use crate::sink::{ImageInfo, Sink, StripEncoder};
use crate::stats::Stats;
use crate::strip_bins::{BinActivator, StripBins};

/// How to run a render (everything that does not change the picture, plus the crop).
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Worker threads; 0 = one per core. With 1, the whole render (strips and the
    /// sink's writing) runs on the calling thread; with more, the workers render
    /// while the calling thread writes.
    pub threads: usize,
    /// Render only this window of the image (half-open pixel rectangle, like
    /// RenderMan's CropWindow in pixels). Its pixels equal the same window of the
    /// full image.
    pub crop: Option<Rect>,
}

/// The pixels a render of a `w`×`h` image produces: the crop window, checked to be
/// non-empty and inside the image, or the whole image.
pub fn render_window(w: u32, h: u32, crop: Option<Rect>) -> Result<Rect> {
    let full = Rect::new(0, 0, i64::from(w), i64::from(h));
    let Some(c) = crop else {
        return Ok(full);
    };
    if c.x0 < 0 || c.y0 < 0 || c.x1 > full.x1 || c.y1 > full.y1 || c.x0 >= c.x1 || c.y0 >= c.y1 {
        return Err(Error::Usage(format!(
            "crop window {},{},{},{} is empty or outside the {w}×{h} image",
            c.x0, c.x1, c.y0, c.y1
        )));
    }
    Ok(c)
}

/// Renders `scene` and streams its strips, top to bottom, into `sink`.
/// Returns the render statistics.
pub fn render(scene: &Scene, opts: &RenderOptions, sink: &mut dyn Sink) -> Result<Stats> {
    let t_start = Instant::now();
    let mut stats = Stats::default();
    if scene.materials.iter().any(|m| m.displacement.is_some()) {
        // Only micropolygons can move: the triangle hiders bend the normal instead.
        let hider = match scene.render.hider {
            HiderKind::Reference => Some("reference"),
            HiderKind::Scanline => Some("scanline"),
            HiderKind::Reyes => None,
        };
        if let Some(hider) = hider {
            stats.warn(&format!(
                "the {hider} hider applies displacement shaders as bump mapping only (the reyes hider moves the surface)"
            ));
        }
    }
    let (w, h) = (scene.image.width, scene.image.height);
    let window = render_window(w, h, opts.crop)?;

    let threads = if opts.threads == 0 {
        rayon::current_num_threads().max(1)
    } else {
        opts.threads
    };
    // With more than one thread, the workers: built first, since the set-up runs
    // on them too (the patch table, `ReyesHider::new`'s binning).
    let pool = if threads == 1 {
        None
    } else {
        Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("scanrender-{i}"))
                .build()
                .map_err(|e| Error::Render(format!("cannot start worker threads: {e}")))?,
        )
    };
    let t0 = Instant::now();
    let projection = scene.projection(w, h);
    // The Reyes hider dices the scene's own surfaces; it needs no triangle table.
    let reyes = scene.render.hider == HiderKind::Reyes;
    let world = if reyes {
        WorldTriangles { meshes: Vec::new() }
    } else {
        WorldTriangles::from_scene(scene, &projection)
    };
    let patches = if reyes {
        PatchTable {
            patches: Vec::new(),
        }
    } else {
        let build = || PatchTable::build(scene, &projection);
        match &pool {
            Some(pool) => pool.install(build),
            None => build(),
        }
    };
    stats.triangles_in = world.meshes.iter().map(|m| m.indices.len() as u64).sum();
    stats.t_project = t0.elapsed();

    let filter = Filter::new(scene.image.filter, scene.image.filter_width);
    let pattern = if scene.render.exact_coverage && scene.render.hider == HiderKind::Scanline {
        SamplePattern::exact_x(scene.image.samples, scene.image.seed)
    } else {
        SamplePattern::new(scene.image.samples, scene.image.seed)
    };
    sink.begin(&ImageInfo {
        width: window.width() as u32,
        height: window.height() as u32,
        full_width: w,
        full_height: h,
        origin: (window.x0 as u32, window.y0 as u32),
    })?;
    let encoder = sink.encoder();
    stats.memory_estimate =
        crate::memory::estimate(scene, opts, encoder.as_ref().map(|e| e.bytes_per_pixel));
    // Settings below the smallest used were clamped (patchscan, Reyes dicing).
    if !reyes && !patches.is_empty() && scene.render.flatness < crate::patchscan::MIN_FLATNESS {
        stats.flatness_clamped = Some(scene.render.flatness);
    }
    if reyes {
        let min_rate = scene
            .objects
            .iter()
            .map(|o| o.shading_rate(&scene.render))
            .fold(f32::INFINITY, f32::min);
        if min_rate < crate::hider::reyes::MIN_SHADING_RATE {
            stats.shading_rate_clamped = Some(min_rate);
        }
    }
    // Rows a resumed sink holds already: whole strips from the top of the window.
    let done = i64::from(sink.resume_rows());
    // Shadow maps and the BVH, built when a lookup first needs them.
    let shadows = RenderShadows::new(scene, opts.threads);
    let transparent = crate::hider::transparent_objects(scene);

    let strip_h = i64::from(scene.render.strip_height.max(1));
    if done % strip_h != 0 && window.y0 + done != window.y1 || window.y0 + done > window.y1 {
        return Err(Error::Render(format!(
            "the sink resumes after {done} rows, not a whole number of {strip_h}-row strips"
        )));
    }
    let strips: Vec<Rect> = (window.y0 + done..window.y1)
        .step_by(strip_h as usize)
        .map(|y| Rect {
            x0: window.x0,
            y0: y,
            x1: window.x1,
            y1: (y + strip_h).min(window.y1),
        })
        .collect();
    let region = window.grow(filter.margin());
    let hider: Box<dyn Hider> = match scene.render.hider {
        HiderKind::Reference => Box::new(ReferenceHider),
        HiderKind::Reyes => {
            let t = Instant::now();
            let new = || ReyesHider::new(scene, &projection, region, &strips, filter.margin());
            let h = match &pool {
                Some(pool) => pool.install(new),
                None => new(),
            };
            stats.t_project += t.elapsed();
            Box::new(h)
        }
        HiderKind::Scanline => Box::new(ScanlineHider),
    };
    // The mesh triangles, binned by the first of these strips that samples them.
    let t0 = Instant::now();
    // (Reyes: no meshes in `world`, so empty bins, one per strip.)
    let bins = StripBins::build(scene, &world, &projection, &strips, filter.margin(), region);
    stats.triangles_culled = bins.culled;
    stats.triangles_clipped = bins.clipped_count;
    stats.t_project += t0.elapsed();
    let job = StripJob {
        scene,
        world: &world,
        bins: &bins,
        projection: &projection,
        // Strips a sink receives as floats may be read for z; encoded ones say.
        needs_depth: encoder.as_ref().map_or(true, |e| e.uses_depth),
        shadows: shadows.as_ref().map(|s| s as &dyn ShadowSource),
        transparent: &transparent,
        encoder: encoder.as_ref(),
        patches: &patches,
        hider: hider.as_ref(),
        filter: &filter,
        pattern,
        window,
    };
    let mut tri_activator = BinActivator::new(bins.bins());
    // The hider's own primitives (Reyes), binned likewise.
    let mut own_activator = hider.bins().map(BinActivator::new);
    let patch_bounds = patches
        .patches
        .iter()
        .map(|p| [f64::NEG_INFINITY, p.ymin, f64::INFINITY, p.ymax])
        .collect();
    let mut patch_activator = Activator::new(patch_bounds, region, filter.margin());
    let mut activate = |k: usize| Active {
        tris: tri_activator.active_for(k),
        patches: patch_activator.active_for(strips[k]),
        own: own_activator.as_mut().map(|a| a.active_for(k)),
    };

    if let Some(pool) = &pool {
        // One strip per worker plus one ready for the sink keeps every core busy. The
        // calling thread writes strips while the workers render.
        let in_flight = threads + 1;
        pool.in_place_scope(|scope| {
            let (tx, rx) = mpsc::channel::<(usize, Result<Strip>, Stats)>();
            let job = &job;
            let mut next_spawn = 0;
            let spawn = |k: usize, active: Active| {
                let tx = tx.clone();
                let rect = strips[k];
                // The strip's pixel storage is allocated here, on the thread that also
                // frees it (the sink drops written strips). Allocated on a worker, the
                // strip-sized blocks were freed back into that worker's malloc arena
                // and stranded there between uses: at 16384 px wide the teapot's peak
                // RSS grew by ≈ 1.3 MB over a 2000-row crop.
                let out = StripPixels::new(rect, job.encoder.cloned());
                scope.spawn(move |_| {
                    // A panicking strip must fail the render, not hang it: the
                    // calling thread holds a sender of its own, so it would wait for
                    // this strip forever.
                    let run = std::panic::AssertUnwindSafe(|| job.run(out, &active));
                    let (strip, st) = std::panic::catch_unwind(run).unwrap_or_else(|_| {
                        (
                            Err(Error::Render(format!(
                                "strip {k} failed (a worker panicked)"
                            ))),
                            Stats::default(),
                        )
                    });
                    // The receiver only goes away on an error; nothing to do then.
                    let _ = tx.send((k, strip, st));
                });
            };
            while next_spawn < strips.len().min(in_flight) {
                spawn(next_spawn, activate(next_spawn));
                next_spawn += 1;
            }
            let mut pending = BTreeMap::new();
            let mut next_write = 0;
            while next_write < strips.len() {
                let (k, strip, st) = rx
                    .recv()
                    .map_err(|_| Error::Render("a strip worker died".into()))?;
                stats.merge(&st);
                pending.insert(k, strip?);
                while let Some(strip) = pending.remove(&next_write) {
                    let tw = Instant::now();
                    sink.write_strip(strip)?;
                    stats.t_write += tw.elapsed();
                    next_write += 1;
                    if next_spawn < strips.len() {
                        spawn(next_spawn, activate(next_spawn));
                        next_spawn += 1;
                    }
                }
            }
            Ok(())
        })?;
    } else {
        // One thread means one: each strip is rendered and then written on the
        // calling thread, with no pool and no writer running beside it.
        for (k, &rect) in strips.iter().enumerate() {
            let active = activate(k);
            let out = StripPixels::new(rect, job.encoder.cloned());
            let (strip, st) = job.run(out, &active);
            let strip = strip?;
            stats.merge(&st);
            let tw = Instant::now();
            sink.write_strip(strip)?;
            stats.t_write += tw.elapsed();
        }
    }
    let tw = Instant::now();
    sink.finish()?;
    stats.t_write += tw.elapsed();
    let textures = scene.texture_refs();
    stats.textures_referenced = textures.len() as u64;
    stats.textures_opened = textures.iter().filter(|t| t.is_open()).count() as u64;
    if let Some(s) = &shadows {
        stats.shadows = s.stats();
    }
    stats.t_total = t_start.elapsed();
    Ok(stats)
}

/// The active-patch list, maintained incrementally as strips move down the
/// image: patches enter when the strip's sample rows reach their y-min and
/// leave once the rows have passed their y-max. (Mesh triangles are activated
/// from their bins, [`BinActivator`], by the same rule.)
struct Activator {
    /// Raster bounds (x0, y0, x1, y1) of the table's primitives, sorted by y0.
    bounds: Vec<[f64; 4]>,
    /// Sample region of the whole render (window plus margin), for x culling.
    region: Rect,
    margin: i64,
    next: usize,
    active: Vec<u32>,
}

impl Activator {
    fn new(bounds: Vec<[f64; 4]>, region: Rect, margin: i64) -> Self {
        Activator {
            bounds,
            region,
            margin,
            next: 0,
            active: Vec::new(),
        }
    }

    /// Primitives (table indices, in y order) whose bound meets the sample rows of
    /// `strip` (strip ± margin).
    /// Strips must be asked for top to bottom.
    fn active_for(&mut self, strip: Rect) -> Vec<u32> {
        let (sy0, sy1) = (
            (strip.y0 - self.margin) as f64,
            (strip.y1 + self.margin) as f64,
        );
        let (rx0, ry0, rx1) = (
            self.region.x0 as f64,
            self.region.y0 as f64,
            self.region.x1 as f64,
        );
        let b = &self.bounds;
        // Pixel rows [sy0, sy1) hold samples with y in [sy0, sy1): a bound reaches
        // them iff y0 < sy1 and y1 >= sy0.
        while self.next < b.len() && b[self.next][1] < sy1 {
            let [x0, _, x1, y1] = b[self.next];
            if x1 >= rx0 && x0 < rx1 && y1 >= ry0 {
                self.active.push(self.next as u32);
            }
            self.next += 1;
        }
        self.active.retain(|&i| b[i as usize][3] >= sy0);
        self.active.clone()
    }
}

/// What the strip scheduler found active in one strip.
struct Active {
    /// Mesh triangles (slots of [`StripBins`]).
    tris: Vec<u32>,
    /// Patches (indices into the `PatchTable`).
    patches: Vec<u32>,
    /// The hider's own primitives (slots of [`Hider::bins`]), if it has them.
    own: Option<Vec<u32>>,
}

/// What every strip worker shares.
struct StripJob<'a> {
    scene: &'a Scene,
    /// The scene's meshes (patch objects empty: each strip makes its own).
    world: &'a WorldTriangles<'a>,
    bins: &'a StripBins,
    projection: &'a crate::camera::Projection,
    needs_depth: bool,
    shadows: Option<&'a dyn ShadowSource>,
    transparent: &'a [bool],
    encoder: Option<&'a StripEncoder>,
    patches: &'a PatchTable,
    hider: &'a dyn Hider,
    filter: &'a Filter,
    pattern: SamplePattern,
    window: Rect,
}

impl StripJob<'_> {
    /// Renders the pixels of `out.rect` (one strip) from its active triangles and
    /// patches into `out`, and runs the encoder's `finish` on it.
    fn run(&self, mut out: StripPixels, active: &Active) -> (Result<Strip>, Stats) {
        let rect = out.rect;
        let mut stats = Stats {
            strips: 1,
            ..Default::default()
        };
        // The strip's own primitive table: the active triangles, plus the quads of
        // the active patches subdivided for this strip's rows only.
        let tp = Instant::now();
        let g = self;
        let region = rect.grow(self.filter.margin());
        let prims = StripPrims::build(
            g.scene,
            g.world,
            g.projection,
            g.bins,
            &active.tris,
            self.patches,
            &active.patches,
            region,
        );
        stats.patch_splits += prims.patch_stats.splits;
        stats.patch_quads += prims.patch_stats.quads;
        stats.patch_capped += prims.patch_stats.capped;
        stats.patch_dropped += prims.patch_stats.dropped;
        stats.t_subdivide += tp.elapsed();
        let ctx = HiderContext {
            scene: g.scene,
            world: &prims.world,
            table: &prims.table,
            projection: g.projection,
            needs_depth: g.needs_depth,
            shadows: g.shadows,
            transparent: g.transparent,
        };
        let all: Vec<u32> = (0..prims.table.tris.len() as u32).collect();
        let (w, rows) = (rect.width(), rect.height());
        let frame = Frame {
            filter: self.filter,
            pattern: &self.pattern,
        };
        let active = active.own.as_deref().unwrap_or(&all);
        self.hider
            .render_strip(&ctx, &frame, active, &mut out, &mut stats);
        stats.pixels += (w * rows) as u64;
        let mut strip = Strip {
            y0: (rect.y0 - self.window.y0) as u32,
            width: w as u32,
            rows: rows as u32,
            rgba: if out.encoder.is_some() {
                Vec::new()
            } else {
                out.rgba
            },
            z: if out.encoder.is_some() {
                Vec::new()
            } else {
                out.z
            },
            encoded: out.encoded,
        };
        let done = match self.encoder.and_then(|e| e.finish.as_ref()) {
            Some(f) => {
                let tf = Instant::now();
                let r = f(&mut strip);
                stats.t_encode += tf.elapsed();
                r
            }
            None => Ok(()),
        };
        (done.map(|()| strip), stats)
    }
}
