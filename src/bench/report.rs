//! The bench's CSV files and Markdown tables.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::pareto_set::{hider_times_at, Row};
use super::scaling::ScaleRow;
use crate::error::{Error, Result};

/// How a set was run, for the record.
pub struct Environment {
    pub quick: bool,
    pub repeats: usize,
    pub load_before: Option<f64>,
    pub load_after: Option<f64>,
    pub seconds: f64,
}

impl Environment {
    fn describe(&self) -> String {
        let load = |l: Option<f64>| l.map_or("?".to_string(), |l| format!("{l:.2}"));
        format!(
            "{} set, {} repeat(s) per setting (median time), load average {} before and {} after, {:.0} s in all",
            if self.quick { "quick (CI-sized)" } else { "default" },
            self.repeats,
            load(self.load_before),
            load(self.load_after),
            self.seconds
        )
    }
}

fn write(path: &Path, text: &str) -> Result<PathBuf> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))?;
    Ok(path.to_path_buf())
}

fn scenes_of(rows: &[Row]) -> Vec<String> {
    let mut s: Vec<String> = Vec::new();
    for r in rows {
        if !s.contains(&r.scene) {
            s.push(r.scene.clone());
        }
    }
    s
}

fn mb(b: u64) -> f64 {
    b as f64 / 1e6
}

/// `pareto.csv` and `pareto.md`.
pub fn pareto(out: &Path, rows: &[Row], env: &Environment) -> Result<Vec<PathBuf>> {
    let mut csv = String::from(
        "scene,hider,samples,shading_rate,flatness,filter,coverage,texture_filter,default,label,\
         seconds,seconds_all,peak_rss_mb,rmse,psnr_db,ssim,pareto,time_over_front,reference\n",
    );
    for r in rows {
        let all: Vec<String> = r.times.iter().map(|t| format!("{t:.4}")).collect();
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},\"{}\",{:.4},{},{:.2},{:.6},{:.3},{:.5},{},{:.3},{}",
            r.scene,
            r.hider,
            r.samples,
            r.shading_rate,
            r.flatness,
            r.filter,
            r.coverage,
            r.texture_filter,
            r.is_default,
            r.label,
            r.seconds,
            all.join(";"),
            mb(r.peak_rss),
            r.error.rmse,
            r.error.psnr,
            r.error.ssim,
            r.pareto,
            r.front_ratio,
            r.reference
        )
        .expect("formatting to a string");
    }
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Run time against error\n\n`scanrender bench`: {}. Time is the whole process \
         (load, render, 16-bit PNG written), peak RSS the render's own VmHWM (its `--stats`); error against the \
         scene's cached reference (reference hider, converged samples, flatness 0.05 px, \
         textures point-sampled; the same reconstruction filter), RMSE and PSNR over \
         sRGB-encoded RGB in [0, 1], SSIM of the 8-bit luma. **Bold**: on the Pareto \
         front (nothing else is both as fast and as accurate); *time / front*: the \
         setting's time over the least time that reaches its error.\n",
        env.describe()
    );
    for scene in scenes_of(rows) {
        let mut rs: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        let own: Vec<Row> = rs.iter().map(|r| (*r).clone()).collect();
        rs.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let _ = writeln!(
            md,
            "## {scene}\n\n![{scene}: time against PSNR](pareto-{scene}.png)\n"
        );
        if let Some(d) = rs.iter().find(|r| r.is_default) {
            let _ = writeln!(
                md,
                "Defaults ({}): **{:.2} dB** PSNR, SSIM {:.4}, {:.3} s — {}.\n",
                d.label,
                d.error.psnr,
                d.error.ssim,
                d.seconds,
                on_front(d)
            );
            let _ = writeln!(
                md,
                "Each hider's least time reaching the defaults' error ({:.2} dB):\n",
                d.error.psnr
            );
            let _ = writeln!(md, "| hider | time (s) | setting |\n|---|---:|---|");
            for (h, best) in hider_times_at(&own, d.error.psnr) {
                match best {
                    Some((t, l)) => {
                        let _ = writeln!(md, "| {h} | {t:.3} | {l} |");
                    }
                    None => {
                        let _ = writeln!(md, "| {h} | — | no swept setting reaches it |");
                    }
                }
            }
            md.push('\n');
        }
        let _ = writeln!(
            md,
            "| setting | time (s) | peak RSS (MB) | RMSE | PSNR (dB) | SSIM | time / front |\n|---|---:|---:|---:|---:|---:|---:|"
        );
        for r in rs {
            let name = if r.is_default {
                format!("{} (defaults)", r.label)
            } else {
                r.label.clone()
            };
            let name = if r.pareto {
                format!("**{name}**")
            } else {
                name
            };
            let _ = writeln!(
                md,
                "| {name} | {:.3} | {:.1} | {:.5} | {:.2} | {:.4} | {:.2} |",
                r.seconds,
                mb(r.peak_rss),
                r.error.rmse,
                r.error.psnr,
                r.error.ssim,
                r.front_ratio
            );
        }
        md.push('\n');
    }
    Ok(vec![
        write(&out.join("pareto.csv"), &csv)?,
        write(&out.join("pareto.md"), &md)?,
    ])
}

fn on_front(r: &Row) -> String {
    if r.pareto {
        "on the Pareto front".to_string()
    } else if r.front_ratio <= 1.1 {
        format!(
            "{:.0} % slower than the front at its error (within 10 %)",
            (r.front_ratio - 1.0) * 100.0
        )
    } else {
        format!(
            "**{:.0} % slower than the front at its error (off it)**",
            (r.front_ratio - 1.0) * 100.0
        )
    }
}

/// What the bench prints: each scene's Pareto-optimal settings and its defaults.
pub fn pareto_summary(rows: &[Row]) -> String {
    let mut s = String::new();
    for scene in scenes_of(rows) {
        let mut rs: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        rs.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let _ = writeln!(s, "{scene}: Pareto-optimal settings (fastest first)");
        for r in rs.iter().filter(|r| r.pareto) {
            let _ = writeln!(
                s,
                "  {:>8.3} s  {:>7.2} dB  {}{}",
                r.seconds,
                r.error.psnr,
                r.label,
                if r.is_default { "  (defaults)" } else { "" }
            );
        }
        if let Some(d) = rs.iter().find(|r| r.is_default) {
            let _ = writeln!(
                s,
                "  defaults: {:.3} s, {:.2} dB: {}",
                d.seconds,
                d.error.psnr,
                on_front(d).replace("**", "")
            );
        }
    }
    s
}

/// `scaling.csv` and `scaling.md`.
pub fn scaling(out: &Path, rows: &[ScaleRow], env: &Environment) -> Result<Vec<PathBuf>> {
    let mut csv = String::from(
        "curve,scene,hider,x,width,height,samples,threads,seconds,runs,peak_rss_mb,geometry_mb,above_geometry_mb\n",
    );
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{:.4},{},{:.2},{:.2},{:.2}",
            r.curve,
            r.scene,
            r.hider,
            r.x,
            r.width,
            r.height,
            r.samples,
            r.threads,
            r.seconds,
            r.runs,
            mb(r.peak_rss),
            mb(r.geometry_bytes),
            r.above_geometry() as f64 / 1e6
        );
    }
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Scaling\n\n`scanrender bench`: {}. Whole-process wall time (median of the \
         runs), peak RSS (the render's own VmHWM) and geometry bytes from the render's own `--stats`; \
         threads 0 = one per core (2 here).\n",
        env.describe()
    );
    for (curve, what, plot) in [
        ("image size", "pixels per side", "scaling-size.png"),
        ("patches", "patches", "scaling-primitives.png"),
        ("triangles", "triangles", "scaling-primitives.png"),
        ("threads", "threads", "scaling-threads.png"),
    ] {
        let rs: Vec<&ScaleRow> = rows.iter().filter(|r| r.curve == curve).collect();
        if rs.is_empty() {
            continue;
        }
        let _ = writeln!(md, "## {curve}\n\n![{curve}]({plot})\n");
        let _ = writeln!(
            md,
            "| scene | hider | {what} | image | spp | threads | time (s) | runs | peak RSS (MB) | geometry (MB) | above geometry (MB) |\n|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"
        );
        for r in rs {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {}×{} | {} | {} | {:.3} | {} | {:.1} | {:.1} | {:.1} |",
                r.scene,
                r.hider,
                r.x,
                r.width,
                r.height,
                r.samples,
                r.threads,
                r.seconds,
                r.runs,
                mb(r.peak_rss),
                mb(r.geometry_bytes),
                r.above_geometry() as f64 / 1e6
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "{}", scaling_summary(rows));
    Ok(vec![
        write(&out.join("scaling.csv"), &csv)?,
        write(&out.join("scaling.md"), &md)?,
    ])
}

/// The ratios the scaling targets are stated in.
pub fn scaling_summary(rows: &[ScaleRow]) -> String {
    let mut s = String::new();
    for hider in ["scanline", "reyes"] {
        let pts: Vec<&ScaleRow> = rows
            .iter()
            .filter(|r| r.curve == "patches" && r.hider == hider)
            .collect();
        if let (Some(a), Some(b)) = (pts.first(), pts.last()) {
            let _ = writeln!(
                s,
                "teapot, {hider}: {} patches {:.3} s, {} patches {:.3} s: ratio {:.2}",
                a.x,
                a.seconds,
                b.x,
                b.seconds,
                b.seconds / a.seconds
            );
        }
    }
    for r in rows.iter().filter(|r| r.curve == "triangles") {
        if Some(r.x)
            == rows
                .iter()
                .filter(|q| q.curve == "triangles")
                .map(|q| q.x)
                .max()
        {
            let _ = writeln!(
                s,
                "bunny, {}: {} triangles at {}×{}: peak {:.1} MB, geometry {:.1} MB, {:.1} MB above geometry",
                r.hider,
                r.x,
                r.width,
                r.height,
                mb(r.peak_rss),
                mb(r.geometry_bytes),
                r.above_geometry() as f64 / 1e6
            );
        }
    }
    s
}
