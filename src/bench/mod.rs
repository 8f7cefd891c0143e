//! `scanrender bench`: run time against error, and scaling, measured and plotted.
//!
//! Two sets, each written to the output folder (docs/benchmarks/ by default) as CSV,
//! a Markdown table and PNG plots:
//!
//! - **pareto**: for each reference scene ([`sweep`]) a converged reference is
//!   rendered once and cached ([`reference`]); then the scene's defaults and a sweep
//!   of the settings that trade time for error are rendered as child processes
//!   ([`child`]: whole-process wall time, median of repeats, and peak RSS) and
//!   compared with it ([`metrics`]: RMSE, PSNR, SSIM). The Pareto-optimal settings
//!   ([`pareto`]) are marked, plotted and printed, and each scene's defaults are
//!   checked against the front.
//! - **scaling** ([`scaling`]): time and peak memory against image size, primitive
//!   count at fixed screen coverage (the teapot pre-split into more patches, the
//!   bunny subdivided into more triangles: [`generate`]) and thread count.
//!
//! Renders run as children of the bench so that each one's memory is its own and
//! its time is what a user waits for; the bench itself only orchestrates, compares
//! and draws.

pub mod child;
pub mod generate;
pub mod metrics;
pub mod pareto;
pub mod pareto_set;
pub mod plot;
pub mod reference;
pub mod report;
pub mod scaling;
pub mod sweep;
pub mod variant;

use std::path::PathBuf;

use crate::error::{Error, Result};

/// Which sets to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sets {
    All,
    Pareto,
    Scaling,
}

/// How to run the bench.
pub struct BenchConfig {
    /// The `scanrender` executable the renders run.
    pub exe: PathBuf,
    /// The repository root (where `scenes/` is).
    pub root: PathBuf,
    /// Where CSV, tables and plots go.
    pub out: PathBuf,
    /// Cached references, generated geometry and scratch files.
    pub cache: PathBuf,
    /// The CI-sized set: tiny images, few settings.
    pub quick: bool,
    /// Renders per setting (the median time is kept).
    pub repeats: usize,
    pub sets: Sets,
    /// Only these scenes of the pareto set (all when empty).
    pub only: Vec<String>,
    /// Only these curves of the scaling set (`size`, `patches`, `triangles`,
    /// `threads`; all when empty).
    pub curves: Vec<String>,
    /// Progress lines.
    pub log: fn(&str),
}

/// What a bench run found (also written to the output folder).
pub struct Outcome {
    pub rows: Vec<pareto_set::Row>,
    pub scaling: Vec<scaling::ScaleRow>,
    pub files: Vec<PathBuf>,
}

/// Median of `v` (the mean of the middle two for an even count).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => s[n / 2],
        _ => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// The machine's load average over the last minute (Linux), for the record.
pub fn load_average() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Runs the bench.
pub fn run(cfg: &BenchConfig) -> Result<Outcome> {
    for d in [&cfg.out, &cfg.cache, &cfg.cache.join("tmp")] {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let runner = child::Runner {
        exe: cfg.exe.clone(),
        scratch: cfg.cache.join("tmp"),
    };
    let load_before = load_average();
    let t0 = std::time::Instant::now();
    let mut out = Outcome {
        rows: Vec::new(),
        scaling: Vec::new(),
        files: Vec::new(),
    };
    if cfg.sets != Sets::Scaling {
        let cache = reference::Cache::new(&cfg.cache.join("references"), &runner)?;
        for scene in sweep::scenes(cfg.quick) {
            if !cfg.only.is_empty() && !cfg.only.iter().any(|n| n == scene.name) {
                continue;
            }
            let rows = pareto_set::run_scene(cfg, &runner, &cache, &scene)
                .map_err(|e| pareto_set::scene_error(scene.name, e))?;
            out.files.push(plot::pareto(&cfg.out, scene.name, &rows)?);
            out.rows.extend(rows);
        }
        let env = report::Environment {
            quick: cfg.quick,
            repeats: cfg.repeats,
            load_before,
            load_after: load_average(),
            seconds: t0.elapsed().as_secs_f64(),
        };
        out.files.extend(report::pareto(&cfg.out, &out.rows, &env)?);
        println!("{}", report::pareto_summary(&out.rows));
    }
    if cfg.sets != Sets::Pareto {
        let t1 = std::time::Instant::now();
        let load = load_average();
        out.scaling = scaling::run(cfg, &runner)?;
        let env = report::Environment {
            quick: cfg.quick,
            repeats: cfg.repeats,
            load_before: load,
            load_after: load_average(),
            seconds: t1.elapsed().as_secs_f64(),
        };
        out.files
            .extend(report::scaling(&cfg.out, &out.scaling, &env)?);
        out.files.extend(plot::scaling(&cfg.out, &out.scaling)?);
        println!("{}", report::scaling_summary(&out.scaling));
    }
    (cfg.log)(&format!(
        "bench done in {:.0} s; wrote {}",
        t0.elapsed().as_secs_f64(),
        out.files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(super::median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
