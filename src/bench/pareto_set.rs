//! The time-against-error set: every bench scene with its sweep, measured against
//! its cached reference.

use std::path::{Path, PathBuf};

use super::child::Runner;
use super::metrics::{self, Error3, Picture};
use super::pareto::{self, Point};
use super::reference::{self, Cache};
use super::sweep::{BenchScene, Setting};
use super::{median, variant, BenchConfig};
use crate::error::{Error, Result};
use crate::overrides::Overrides;
use crate::scene::Scene;

/// One measured setting of one scene.
#[derive(Clone, Debug)]
pub struct Row {
    pub scene: String,
    pub hider: String,
    pub samples: u32,
    pub shading_rate: f32,
    pub flatness: f32,
    /// Reconstruction filter and its width, e.g. "gaussian 2".
    pub filter: String,
    /// "jittered" or "exact".
    pub coverage: String,
    /// The texture look-ups' filter ("-" for a scene without textures).
    pub texture_filter: String,
    /// Whether these are the scene's own settings.
    pub is_default: bool,
    /// What differs from the scene's defaults, for labels ("defaults" for none).
    pub label: String,
    /// Median wall time of the repeats, seconds, and every repeat.
    pub seconds: f64,
    pub times: Vec<f64>,
    /// Largest peak RSS of the repeats, bytes.
    pub peak_rss: u64,
    pub error: Error3,
    /// The reference's file name (in the cache).
    pub reference: String,
    /// Filled in once the scene is done: on the front, and time over the front's.
    pub pareto: bool,
    pub front_ratio: f64,
}

impl Row {
    pub fn point(&self) -> Point {
        Point {
            seconds: self.seconds,
            psnr: self.error.psnr,
        }
    }
}

/// The settings of a render of `scene` resolved to their values, for the table
/// and for merging settings that come to the same render.
#[derive(Clone, Debug, PartialEq)]
struct Resolved {
    hider: String,
    samples: u32,
    shading_rate: f32,
    flatness: f32,
    filter: String,
    coverage: String,
    texture_filter: String,
}

fn resolve(base: &Scene, o: &Overrides, texture_filter: &str) -> Result<Resolved> {
    let mut s = base.clone();
    o.apply(&mut s)?;
    Ok(Resolved {
        hider: s.render.hider.name().to_string(),
        samples: s.image.samples,
        shading_rate: s.render.shading_rate,
        flatness: s.render.flatness,
        filter: format!("{} {}", s.image.filter.name(), s.image.filter_width),
        coverage: if s.render.exact_coverage {
            "exact"
        } else {
            "jittered"
        }
        .to_string(),
        texture_filter: texture_filter.to_string(),
    })
}

/// What `r` changes from `d`, for plot labels.
fn label(r: &Resolved, d: &Resolved) -> String {
    let mut parts = vec![format!("{} {}spp", r.hider, r.samples)];
    if r.shading_rate != d.shading_rate {
        parts.push(format!("rate {}", r.shading_rate));
    }
    if r.flatness != d.flatness {
        parts.push(format!("flat {}", r.flatness));
    }
    if r.filter != d.filter {
        parts.push(r.filter.clone());
    }
    if r.coverage != d.coverage {
        parts.push(r.coverage.clone());
    }
    if r.texture_filter != d.texture_filter {
        parts.push(format!("tex {}", r.texture_filter));
    }
    parts.join(", ")
}

/// Measures every setting of `scene`; returns its rows with the front marked.
pub fn run_scene(
    cfg: &BenchConfig,
    runner: &Runner,
    cache: &Cache,
    scene: &BenchScene,
) -> Result<Vec<Row>> {
    let file = cfg.root.join(scene.file);
    let base = Scene::load(&file)?;
    let table = variant::read(&file)?;
    let own_tex = if scene.textured {
        variant::texture_filters(&table).join("+")
    } else {
        "-".to_string()
    };
    let variants = cfg.cache.join("variants");
    // The scene file to render for a texture filter (the scene itself for its own).
    let scene_for = |tex: Option<&str>| -> Result<PathBuf> {
        match tex {
            Some(f) if scene.textured && f != own_tex => {
                let mut t = table.clone();
                variant::set_texture_filter(&mut t, f);
                variant::write(&file, t, &variants, &format!("{}-tex-{f}", scene.name))
            }
            _ => Ok(file.clone()),
        }
    };
    let size = |mut o: Overrides| {
        o.width = Some(scene.size.0);
        o.height = Some(scene.size.1);
        o
    };
    let default = resolve(&base, &size(Overrides::default()), &own_tex)?;
    let mut done: Vec<Resolved> = Vec::new();
    let mut rows = Vec::new();
    let out = cfg.cache.join("tmp").join(format!("{}.png", scene.name));
    for (i, setting) in scene.settings.iter().enumerate() {
        let Setting {
            overrides,
            texture_filter,
        } = setting;
        let o = size(overrides.clone());
        let tex = texture_filter.map_or(own_tex.clone(), str::to_string);
        let r = resolve(&base, &o, &tex)?;
        if done.contains(&r) {
            continue;
        }
        done.push(r.clone());
        let scene_file = scene_for(texture_filter.as_deref())?;
        // The reference: the same filter, converged; textures point-sampled.
        let ref_file = if scene.textured {
            scene_for(Some("point"))?
        } else {
            file.clone()
        };
        let ro = reference::overrides(scene, &o);
        let (ref_path, fresh) = cache.get(runner, scene.name, &ref_file, &ro)?;
        if fresh {
            (cfg.log)(&format!(
                "{}: reference rendered ({})",
                scene.name,
                ref_path.display()
            ));
        }
        let mut args = o.to_args();
        args.extend(["--bit-depth".into(), "16".into()]);
        let mut times = Vec::new();
        let mut peak = 0;
        for _ in 0..cfg.repeats.max(1) {
            let m = runner.render(&scene_file, &out, &args)?;
            times.push(m.seconds);
            peak = peak.max(m.peak_rss);
        }
        let error = metrics::compare(&Picture::load(&out)?, &Picture::load(&ref_path)?)?;
        let row = Row {
            scene: scene.name.to_string(),
            hider: r.hider.clone(),
            samples: r.samples,
            shading_rate: r.shading_rate,
            flatness: r.flatness,
            filter: r.filter.clone(),
            coverage: r.coverage.clone(),
            texture_filter: r.texture_filter.clone(),
            is_default: i == 0,
            label: label(&r, &default),
            seconds: median(&times),
            times,
            peak_rss: peak,
            error,
            reference: file_name(&ref_path),
            pareto: false,
            front_ratio: 1.0,
        };
        (cfg.log)(&format!(
            "{}: {:<44} {:>8.3} s {:>7.2} dB  SSIM {:.4}",
            scene.name, row.label, row.seconds, row.error.psnr, row.error.ssim
        ));
        rows.push(row);
    }
    let _ = std::fs::remove_file(&out);
    mark_front(&mut rows);
    Ok(rows)
}

/// Marks the Pareto-optimal rows of one scene and each row's time over the front's.
pub fn mark_front(rows: &mut [Row]) {
    let pts: Vec<Point> = rows.iter().map(Row::point).collect();
    for i in pareto::front(&pts) {
        rows[i].pareto = true;
    }
    for r in rows.iter_mut() {
        r.front_ratio = pareto::time_ratio(&pts, r.point());
    }
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Each hider's least time reaching at least `psnr` dB among `rows` (one scene).
pub fn hider_times_at(rows: &[Row], psnr: f64) -> Vec<(String, Option<(f64, String)>)> {
    let mut hiders: Vec<String> = Vec::new();
    for r in rows {
        if !hiders.contains(&r.hider) {
            hiders.push(r.hider.clone());
        }
    }
    hiders
        .into_iter()
        .map(|h| {
            let best = rows
                .iter()
                .filter(|r| r.hider == h && r.error.psnr >= psnr)
                .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
                .map(|r| (r.seconds, r.label.clone()));
            (h, best)
        })
        .collect()
}

/// A failed setting is reported with its scene.
pub fn scene_error(scene: &str, e: Error) -> Error {
    Error::Render(format!("bench scene {scene}: {e}"))
}
