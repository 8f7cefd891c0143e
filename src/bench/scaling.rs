//! Scaling curves: whole-process time and peak memory against image size, against
//! primitive count at fixed screen coverage, and against thread count.
//!
//! Each point is a child render ([`super::child`]) with `--stats`, whose geometry
//! bytes are read from the child's own report, so "memory above geometry" is the
//! peak RSS less what the scene's meshes and patches hold.

use std::path::{Path, PathBuf};

use super::child::Runner;
use super::generate;
use super::{median, variant, BenchConfig};
use crate::error::{Error, Result};

/// One point of a scaling curve.
#[derive(Clone, Debug)]
pub struct ScaleRow {
    /// "image size", "patches", "triangles" or "threads".
    pub curve: &'static str,
    pub scene: &'static str,
    pub hider: &'static str,
    /// The curve's variable: pixels per side, primitives, threads.
    pub x: u64,
    pub width: u32,
    pub height: u32,
    pub samples: u32,
    /// 0 = one per core.
    pub threads: usize,
    pub seconds: f64,
    pub runs: usize,
    pub peak_rss: u64,
    pub geometry_bytes: u64,
}

impl ScaleRow {
    /// Peak RSS less the scene's geometry, bytes.
    pub fn above_geometry(&self) -> i64 {
        self.peak_rss as i64 - self.geometry_bytes as i64
    }
}

/// One render configuration of a curve.
struct Job<'a> {
    curve: &'static str,
    scene: &'static str,
    file: &'a Path,
    hider: &'static str,
    x: u64,
    size: (u32, u32),
    samples: u32,
    threads: usize,
    runs: usize,
}

fn measure(runner: &Runner, out: &Path, j: &Job, log: fn(&str)) -> Result<ScaleRow> {
    let args: Vec<String> = [
        "--hider",
        j.hider,
        "--width",
        &j.size.0.to_string(),
        "--height",
        &j.size.1.to_string(),
        "--samples",
        &j.samples.to_string(),
        "--threads",
        &j.threads.to_string(),
        "--stats",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (mut times, mut peak, mut geo) = (Vec::new(), 0, 0);
    for _ in 0..j.runs.max(1) {
        let m = runner.render(j.file, out, &args)?;
        times.push(m.seconds);
        peak = peak.max(m.peak_rss);
        geo = stat(&m.stderr, "geometry bytes").unwrap_or(0);
    }
    let _ = std::fs::remove_file(out);
    let row = ScaleRow {
        curve: j.curve,
        scene: j.scene,
        hider: j.hider,
        x: j.x,
        width: j.size.0,
        height: j.size.1,
        samples: j.samples,
        threads: j.threads,
        seconds: median(&times),
        runs: times.len(),
        peak_rss: peak,
        geometry_bytes: geo,
    };
    log(&format!(
        "scaling {:<10} {:<7} {:<8} x = {:>9}: {:>8.3} s  peak {:>8.1} MB  above geometry {:>8.1} MB",
        row.curve,
        row.scene,
        row.hider,
        row.x,
        row.seconds,
        row.peak_rss as f64 / 1e6,
        row.above_geometry() as f64 / 1e6
    ));
    Ok(row)
}

/// The number after `key` on a line of a `--stats` report.
pub(crate) fn stat(report: &str, key: &str) -> Option<u64> {
    report
        .lines()
        .find_map(|l| l.trim_start().strip_prefix(key))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

/// A copy of `scene` whose first object reads `data` instead.
fn with_data(scene: &Path, data: &Path, dir: &Path, name: &str) -> Result<PathBuf> {
    let mut t = variant::read(scene)?;
    let objs = t
        .get_mut("object")
        .and_then(|o| o.as_array_mut())
        .ok_or_else(|| Error::Render(format!("{}: no [[object]]", scene.display())))?;
    let first = objs[0]
        .as_table_mut()
        .ok_or_else(|| Error::Render(format!("{}: bad [[object]]", scene.display())))?;
    // Absolute: the variant lives in another folder than `data` is relative to.
    let data = std::fs::canonicalize(data).map_err(|e| Error::io(data, e))?;
    first.insert(
        "file".into(),
        toml::Value::String(data.to_string_lossy().into_owned()),
    );
    variant::write(scene, t, dir, name)
}

/// Runs every curve.
pub fn run(cfg: &BenchConfig, runner: &Runner) -> Result<Vec<ScaleRow>> {
    let q = cfg.quick;
    let gen = cfg.cache.join("gen");
    std::fs::create_dir_all(&gen).map_err(|e| Error::io(&gen, e))?;
    let out = cfg.cache.join("tmp").join("scaling.png");
    let bunny = cfg.root.join("scenes/bunny.toml");
    let teapot = cfg.root.join("scenes/teapot-patches.toml");
    let mut rows = Vec::new();
    let runs = |big: bool| if big { 1 } else { cfg.repeats.max(1) };
    let wants = |curve: &str| cfg.curves.is_empty() || cfg.curves.iter().any(|c| c == curve);
    // A curve's points: none when the curve is not asked for, else the quick or
    // the full set.
    fn points<'a, T>(wanted: bool, quick: bool, small: &'a [T], full: &'a [T]) -> &'a [T] {
        match (wanted, quick) {
            (false, _) => &[],
            (true, true) => small,
            (true, false) => full,
        }
    }
    let mut go = |j: Job| -> Result<()> {
        rows.push(measure(runner, &out, &j, cfg.log)?);
        Ok(())
    };

    // Image size: 1 sample per pixel, so the curve is the per-pixel and per-strip
    // cost of the pipeline (what docs/benchmarks.md's memory tables measure).
    let sizes: &[u32] = points(
        wants("size"),
        q,
        &[128, 256],
        &[1024, 2048, 4096, 8192, 16384, 32768],
    );
    for &s in sizes {
        go(Job {
            curve: "image size",
            scene: "bunny",
            file: &bunny,
            hider: "scanline",
            x: u64::from(s),
            size: (s, s),
            samples: 1,
            threads: 0,
            runs: runs(s > 4096),
        })?;
    }
    let reyes_sizes: &[u32] = points(wants("size"), q, &[128, 256], &[1024, 2048, 4096, 8192]);
    for &s in reyes_sizes {
        go(Job {
            curve: "image size",
            scene: "teapot",
            file: &teapot,
            hider: "reyes",
            x: u64::from(s),
            size: (s, s),
            samples: 1,
            threads: 0,
            runs: runs(s > 4096),
        })?;
    }

    // Patches at fixed coverage: the teapot pre-split, both hiders.
    let levels: &[u32] = points(wants("patches"), q, &[0, 1, 2], &[0, 1, 2, 3, 4, 5]);
    let tea_size = if q { (128, 96) } else { (1024, 768) };
    for &l in levels {
        let data = gen.join(format!("teapot-split{l}"));
        let n = generate::split_teaset(&cfg.root.join("scenes/data/teapot"), l, &data)?;
        let file = with_data(&teapot, &data, &gen, &format!("teapot-split{l}"))?;
        for hider in ["scanline", "reyes"] {
            go(Job {
                curve: "patches",
                scene: "teapot",
                file: &file,
                hider,
                x: n as u64,
                size: tea_size,
                samples: 16,
                threads: 0,
                runs: runs(false),
            })?;
        }
    }

    // Triangles at fixed coverage: the bunny subdivided, at 4096² (1 spp).
    let cuts: &[u32] = points(wants("triangles"), q, &[1, 2], &[1, 2, 3, 4, 6, 9]);
    let mesh_size = if q { 256 } else { 4096 };
    for &n in cuts {
        let data = gen.join(format!("bunny-sub{n}.obj"));
        let (_, tris) =
            generate::subdivide_obj(&cfg.root.join("scenes/data/stanford-bunny.obj"), n, &data)?;
        let file = with_data(&bunny, &data, &gen, &format!("bunny-sub{n}"))?;
        let big = tris > 1_000_000;
        for hider in ["scanline", "reyes"] {
            if hider == "reyes" && tris > 2_000_000 && !q {
                continue;
            }
            go(Job {
                curve: "triangles",
                scene: "bunny",
                file: &file,
                hider,
                x: tris as u64,
                size: (mesh_size, mesh_size),
                samples: 1,
                threads: 0,
                runs: runs(big),
            })?;
        }
        // The OBJ files are regenerated every run (never stale) and left in the
        // cache for bench/scaling.sh, which times the biggest again.
    }

    // Threads: 1 … 4 on the 2-core machine (3 and 4 oversubscribe it).
    let threads: &[usize] = points(wants("threads"), q, &[1, 2], &[1, 2, 3, 4]);
    let (bs, ts) = if q {
        ((256, 256), (128, 96))
    } else {
        ((4096, 4096), (1600, 1200))
    };
    for &t in threads {
        go(Job {
            curve: "threads",
            scene: "bunny",
            file: &bunny,
            hider: "scanline",
            x: t as u64,
            size: bs,
            samples: 4,
            threads: t,
            runs: runs(false),
        })?;
        go(Job {
            curve: "threads",
            scene: "teapot",
            file: &teapot,
            hider: "reyes",
            x: t as u64,
            size: ts,
            samples: 16,
            threads: t,
            runs: runs(false),
        })?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    #[test]
    fn stats_lines_are_read() {
        let r = "counts:\n  triangles     12\n  geometry bytes          135036756\n";
        assert_eq!(super::stat(r, "geometry bytes"), Some(135036756));
        assert_eq!(super::stat(r, "triangles"), Some(12));
        assert_eq!(super::stat(r, "missing"), None);
    }
}
