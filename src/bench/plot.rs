//! PNG plots with `plotters`, drawn into a pixel buffer and encoded by `image`.
//!
//! Text is set in DejaVu Sans, bundled in `assets/fonts/` and registered with
//! plotters' `ab_glyph` backend, so drawing needs no system fonts (nor
//! fontconfig or freetype): the plots come out the same on a bare CI machine.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;

use super::pareto_set::Row;
use super::scaling::ScaleRow;
use crate::error::{Error, Result};

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const SANS: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(SANS, FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the bundled DejaVu Sans is a valid font"));
    });
}

fn err(e: impl std::fmt::Debug) -> Error {
    Error::Render(format!("bench plot: {e:?}"))
}

/// Renders `draw` into a `w`×`h` RGB image and writes it as PNG.
fn png(
    path: &Path,
    (w, h): (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<()>,
) -> Result<PathBuf> {
    register_font();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(root.clone())?;
        root.present().map_err(err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).expect("buffer of the image's size");
    img.save(path)
        .map_err(|e| Error::Render(format!("{}: {e}", path.display())))?;
    Ok(path.to_path_buf())
}

/// An axis label: three significant digits, no trailing zeros (plotters' default
/// prints log-axis ticks as 0.30000000000000004).
fn tick(x: &f64) -> String {
    let x = *x;
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Colours by hider (and a fallback).
fn colour(name: &str) -> RGBColor {
    match name {
        "scanline" => RGBColor(31, 119, 180),
        "reyes" => RGBColor(214, 39, 40),
        "reference" => RGBColor(44, 160, 44),
        _ => RGBColor(148, 103, 189),
    }
}

/// A padded range around `v` (log-padded when `log`).
fn span(v: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    if log {
        let lo = lo.max(1e-6);
        (lo / 1.4, hi.max(lo * 1.01) * 1.4)
    } else {
        let pad = ((hi - lo) * 0.08).max(0.5);
        (lo - pad, hi + pad)
    }
}

/// Time against PSNR for one scene: points by hider, the front as a step line,
/// the defaults ringed.
pub fn pareto(dir: &Path, scene: &str, rows: &[Row]) -> Result<PathBuf> {
    let path = dir.join(format!("pareto-{scene}.png"));
    let psnr = |r: &Row| r.error.psnr.min(120.0);
    png(&path, (1000, 640), |root| {
        let (x0, x1) = span(rows.iter().map(|r| r.seconds), true);
        let (y0, y1) = span(rows.iter().map(psnr), false);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{scene}: time against error (Pareto front in black)"),
                (SANS, 22),
            )
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("whole-process time (s, log scale)")
            .y_desc("PSNR against the reference (dB)")
            .x_labels(10)
            .x_label_formatter(&tick)
            .label_style((SANS, 14))
            .axis_desc_style((SANS, 15))
            .draw()
            .map_err(err)?;
        let mut front: Vec<&Row> = rows.iter().filter(|r| r.pareto).collect();
        front.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        // The front as a step function: the best PSNR reachable by each time.
        let mut steps = Vec::new();
        for (i, r) in front.iter().enumerate() {
            if i > 0 {
                steps.push((r.seconds, psnr(front[i - 1])));
            }
            steps.push((r.seconds, psnr(r)));
        }
        if let Some(last) = front.last() {
            steps.push((x1, psnr(last)));
        }
        chart
            .draw_series(LineSeries::new(steps, BLACK.stroke_width(2)))
            .map_err(err)?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        let mut hiders: Vec<&str> = Vec::new();
        for r in rows {
            if !hiders.contains(&r.hider.as_str()) {
                hiders.push(&r.hider);
            }
        }
        for h in hiders {
            let c = colour(h);
            chart
                .draw_series(
                    rows.iter()
                        .filter(|r| r.hider == h)
                        .map(|r| Circle::new((r.seconds, psnr(r)), 5, c.filled())),
                )
                .map_err(err)?
                .label(h)
                .legend(move |(x, y)| Circle::new((x + 9, y), 5, c.filled()));
        }
        for r in &front {
            chart
                .draw_series(std::iter::once(Text::new(
                    r.label.clone(),
                    (r.seconds, psnr(r)),
                    (SANS, 12).into_font().color(&BLACK.mix(0.8)),
                )))
                .map_err(err)?;
        }
        if let Some(d) = rows.iter().find(|r| r.is_default) {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (d.seconds, psnr(d)),
                    11,
                    BLACK.stroke_width(2),
                )))
                .map_err(err)?
                .label("defaults")
                .legend(|(x, y)| Circle::new((x + 9, y), 7, BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((SANS, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        Ok(())
    })
}

/// One log–log panel: `y(row)` against `row.x` for each (scene, hider) series.
fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    (xd, yd): (&str, &str),
    rows: &[&ScaleRow],
    y: fn(&ScaleRow) -> f64,
    (log_x, log_y): (bool, bool),
) -> Result<()> {
    let (x0, x1) = span(rows.iter().map(|r| r.x as f64), log_x);
    let (y0, y1) = span(rows.iter().map(|r| y(r)), log_y);
    let mut series: Vec<(&str, &str, &str)> = Vec::new();
    for r in rows {
        if !series.contains(&(r.curve, r.scene, r.hider)) {
            series.push((r.curve, r.scene, r.hider));
        }
    }
    let mut b = ChartBuilder::on(area);
    b.caption(title, (SANS, 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(60);
    // Four axis combinations have four coordinate types.
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(xd)
                .y_desc(yd)
                .x_labels(10)
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .label_style((SANS, 13))
                .axis_desc_style((SANS, 14))
                .draw()
                .map_err(err)?;
            for (i, &(curve, scene, hider)) in series.iter().enumerate() {
                let c = if scene == "teapot" {
                    colour(hider).mix(0.55)
                } else {
                    colour(hider).mix(1.0)
                };
                let pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| (r.curve, r.scene, r.hider) == (curve, scene, hider))
                    .map(|r| (r.x as f64, y(r)))
                    .collect();
                let style = ShapeStyle::from(c).stroke_width(2);
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(err)?
                    .label(format!("{scene} {hider}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                let _ = i;
                chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, c.filled())))
                    .map_err(err)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .label_font((SANS, 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }};
    }
    match (log_x, log_y) {
        (true, true) => draw!(b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())),
        (true, false) => draw!(b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)),
        (false, true) => draw!(b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())),
        (false, false) => draw!(b.build_cartesian_2d(x0..x1, y0..y1)),
    }
    Ok(())
}

fn secs(r: &ScaleRow) -> f64 {
    r.seconds
}

fn peak_mb(r: &ScaleRow) -> f64 {
    r.peak_rss as f64 / 1e6
}

fn above_mb(r: &ScaleRow) -> f64 {
    (r.above_geometry() as f64 / 1e6).max(0.1)
}

/// `scaling-size.png`, `scaling-primitives.png`, `scaling-threads.png`.
pub fn scaling(dir: &Path, rows: &[ScaleRow]) -> Result<Vec<PathBuf>> {
    let of = |curves: &[&str]| -> Vec<&ScaleRow> {
        rows.iter().filter(|r| curves.contains(&r.curve)).collect()
    };
    let mut out = Vec::new();
    let size = of(&["image size"]);
    if !size.is_empty() {
        out.push(png(&dir.join("scaling-size.png"), (1200, 520), |root| {
            let p = root.split_evenly((1, 2));
            panel(
                &p[0],
                "time against image size (1 spp)",
                ("pixels per side", "time (s)"),
                &size,
                secs,
                (true, true),
            )?;
            panel(
                &p[1],
                "peak memory against image size",
                ("pixels per side", "peak RSS (MB)"),
                &size,
                peak_mb,
                (true, true),
            )
        })?);
    }
    let prims = of(&["patches", "triangles"]);
    if !prims.is_empty() {
        out.push(png(
            &dir.join("scaling-primitives.png"),
            (1200, 520),
            |root| {
                let p = root.split_evenly((1, 2));
                panel(
                    &p[0],
                    "time against primitives (fixed coverage)",
                    ("primitives", "time (s)"),
                    &prims,
                    secs,
                    (true, true),
                )?;
                panel(
                    &p[1],
                    "memory above geometry against primitives",
                    ("primitives", "peak RSS − geometry (MB)"),
                    &prims,
                    above_mb,
                    (true, true),
                )
            },
        )?);
    }
    let threads = of(&["threads"]);
    if !threads.is_empty() {
        out.push(png(
            &dir.join("scaling-threads.png"),
            (1200, 520),
            |root| {
                let p = root.split_evenly((1, 2));
                panel(
                    &p[0],
                    "time against threads (2 cores)",
                    ("threads", "time (s)"),
                    &threads,
                    secs,
                    (false, false),
                )?;
                panel(
                    &p[1],
                    "peak memory against threads",
                    ("threads", "peak RSS (MB)"),
                    &threads,
                    peak_mb,
                    (false, false),
                )
            },
        )?);
    }
    Ok(out)
}
