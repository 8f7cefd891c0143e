//! The `scanrender` command: a thin layer over the library.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use scanrender::band::{Band, PartInfo};
use scanrender::film::{Rect, Strip};
use scanrender::filter::FilterKind;
use scanrender::fingerprint::Fingerprint;
use scanrender::overrides::Overrides;
use scanrender::scene::{HiderKind, MAX_IMAGE_SIDE};
use scanrender::sink::{exr::ExrCompression, exr::ExrSink, png::PngSink, ImageInfo, Sink};
use scanrender::{render, Error, RenderOptions, Result, Scene};

#[derive(Parser)]
#[command(
    name = "scanrender",
    version,
    about = "Scan-line / Reyes renderer for very large images, streamed in strips"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
// Parsed once per process: the size of the larger variant costs nothing.
#[allow(clippy::large_enum_variant)]
enum Command {
    /// Render a scene (TOML, or RenderMan RIB: .rib, .rib.gz, or - for standard
    /// input) to a PNG or OpenEXR file.
    Render(RenderArgs),
    /// Join band parts (from `render --band K/N`) into one PNG or OpenEXR file,
    /// identical to rendering it in one process.
    Merge(MergeArgs),
    /// Measure run time against error (Pareto fronts) and scaling, and write CSV,
    /// Markdown tables and plots (run from the repository root; docs/benchmarks.md).
    Bench(BenchArgs),
    /// Render a cube environment map of the scene seen from a point (six 90° views
    /// through the same pipeline, stacked +x, −x, +y, −y, +z, −z into one image six
    /// times as tall as wide), for `environment` lookups by a reflecting object.
    Envmap(EnvmapArgs),
}

#[derive(Parser)]
struct BenchArgs {
    /// The CI-sized set: tiny images, few settings, one repeat (written to
    /// target/bench-quick unless --out is given).
    #[arg(long)]
    quick: bool,
    /// Which sets: all, pareto (time against error) or scaling.
    #[arg(long, default_value = "all", value_parser = ["all", "pareto", "scaling"])]
    set: String,
    /// Only these scenes of the pareto set (bunny, teapot, textured-plane, showcase).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Only these curves of the scaling set.
    #[arg(long, value_delimiter = ',', value_parser = ["size", "patches", "triangles", "threads"])]
    curve: Vec<String>,
    /// Renders per setting; the median time is kept (default 3, quick 1).
    #[arg(long)]
    repeats: Option<usize>,
    /// Output folder for CSV, tables and plots (default docs/benchmarks).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for cached references and generated geometry (default target/bench-cache).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// The repository root, where scenes/ is (default: the current folder).
    #[arg(long, default_value = ".")]
    root: PathBuf,
}

#[derive(Parser)]
struct EnvmapArgs {
    /// Scene file (TOML; see docs/scene-format.md).
    scene: PathBuf,
    #[command(flatten)]
    out: OutputArgs,
    /// The point the map is seen from (the reflecting object's centre).
    #[arg(long, value_name = "X,Y,Z")]
    from: String,
    /// Texels along each face's side.
    #[arg(long, default_value_t = 256)]
    size: u32,
    /// Leave out the object of this name (the reflecting object itself, whose map
    /// need not exist yet); repeatable.
    #[arg(long, value_name = "NAME")]
    hide: Vec<String>,
    /// Override [image] samples (per pixel).
    #[arg(long)]
    samples: Option<u32>,
    /// Threads (0 = one per core; 1 = everything on one thread, no pool).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// The output file and its encoding (shared by render and merge).
#[derive(Args)]
struct OutputArgs {
    /// Output image; the extension picks the format: .png or .exr. A RIB scene may
    /// name it with Display instead (this option overrides it).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// PNG bits per channel: 8 or 16 (default 8; a RIB scene's Quantize may ask
    /// for 16).
    #[arg(long, value_parser = parse_bit_depth)]
    bit_depth: Option<u8>,
    /// Write PNG with an alpha channel (coverage).
    #[arg(long)]
    alpha: bool,
    /// EXR colour and alpha as 16-bit half floats (Z stays 32-bit).
    #[arg(long)]
    exr_half: bool,
    /// EXR compression: none, rle (run-length, the default: the fastest to write),
    /// zips (zlib per line), zip (zlib per 16 lines), piz (wavelet).
    #[arg(long, default_value = "rle", value_parser = ["none", "rle", "zips", "zip", "piz"])]
    exr_compression: String,
}

#[derive(Parser)]
struct MergeArgs {
    #[command(flatten)]
    out: OutputArgs,
    /// The band parts (EXR files written by `render --band K/N`), in any order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Threads for encoding and compressing the output (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

#[derive(Parser)]
struct RenderArgs {
    /// Scene file: TOML (docs/scene-format.md), or RenderMan RIB (.rib, .rib.gz;
    /// `-` reads RIB from standard input; docs/rib.md).
    scene: PathBuf,
    #[command(flatten)]
    out: OutputArgs,
    /// Override [image] width.
    #[arg(long)]
    width: Option<u32>,
    /// Override [image] height.
    #[arg(long)]
    height: Option<u32>,
    /// Override [image] samples (per pixel).
    #[arg(long)]
    samples: Option<u32>,
    /// Override [render] hider.
    #[arg(long, value_parser = ["scanline", "reference", "reyes"])]
    hider: Option<String>,
    /// Override [image] filter: box, triangle, gaussian, catmull-rom, mitchell.
    #[arg(long, value_parser = ["box", "triangle", "gaussian", "catmull-rom", "mitchell"])]
    filter: Option<String>,
    /// Override [image] filter_width (pixels).
    #[arg(long)]
    filter_width: Option<f32>,
    /// Override [image] seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Threads (0 = one per core; 1 = everything on one thread, no pool).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Override [render] strip_height (rows per strip).
    #[arg(long)]
    strip_height: Option<u32>,
    /// Render only the pixel window [X0,X1)×[Y0,Y1); its pixels equal that window of the full image.
    #[arg(long, value_name = "X0,X1,Y0,Y1")]
    crop: Option<String>,
    /// Render band K of N horizontal bands of whole strips (0 <= K < N; a Slurm
    /// array index) to an EXR part for `scanrender merge`.
    #[arg(long, value_name = "K/N")]
    band: Option<String>,
    /// Keep finished strips on disk as they complete, and continue an interrupted
    /// render of the same scene and settings from them.
    #[arg(long)]
    resume: bool,
    /// Reyes: disable occlusion culling (for measuring it; the picture is unchanged).
    #[arg(long)]
    no_occlusion_culling: bool,
    /// Override [render] shading_rate and every object's shading_rate (micropolygon
    /// area in pixels, Reyes).
    #[arg(long)]
    shading_rate: Option<f32>,
    /// Override [render] flatness (patch flatness tolerance in pixels).
    #[arg(long)]
    flatness: Option<f32>,
    /// Override [render] bucket_size (tile side in pixels; default 64 for the Reyes
    /// hider, 16 for the others; the image is the same for any size).
    #[arg(long)]
    bucket_size: Option<u32>,
    /// Scan-line hider: disable depth coherence (for measurement; same image).
    #[arg(long)]
    no_depth_coherence: bool,
    /// Scan-line hider: disable invisibility coherence (for measurement; same image).
    #[arg(long)]
    no_invisibility_coherence: bool,
    /// Override [render] coverage: jittered point samples, or (scan-line hider only)
    /// exact horizontal coverage of the spans on --samples sub-scanlines per row.
    #[arg(long, value_parser = ["jittered", "exact"])]
    coverage: Option<String>,
    /// Print stage times and counts to stderr (with the memory estimate).
    #[arg(long)]
    stats: bool,
    /// Refuse to render (exit 2) when the memory estimate exceeds this many bytes
    /// (suffixes K, M, G: 512M, 2G).
    #[arg(long, value_name = "BYTES", value_parser = scanrender::memory::parse_bytes)]
    max_memory: Option<u64>,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
}

/// Strips and tiles are large, short-lived allocations made on many threads. glibc's
/// malloc raises its mmap threshold after the first such free and from then on keeps
/// freed strips in per-thread arenas, which showed up as ~25 MB of extra peak RSS on
/// a 16384-wide image. A fixed 1 MiB threshold returns big blocks to the OS at once.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn limit_allocator_retention() {
    // SAFETY: mallopt only adjusts allocator parameters; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn limit_allocator_retention() {}

fn main() -> ExitCode {
    limit_allocator_retention();
    // A killed render removes its `.partial` file (see sink::partial).
    if let Err(e) = scanrender::sink::install_signal_cleanup() {
        eprintln!("scanrender: {e}");
        return ExitCode::from(1);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            // --help and --version are not errors.
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let result = match cli.command {
        Command::Render(args) => run_render(args),
        Command::Merge(args) => run_merge(args),
        Command::Bench(args) => run_bench(args),
        Command::Envmap(args) => run_envmap(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("scanrender: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn usage(msg: impl Into<String>) -> Error {
    Error::Usage(msg.into())
}

fn parse_crop(s: &str) -> Result<Rect> {
    let v: Vec<i64> = s
        .split(',')
        .map(|t| t.trim().parse::<i64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| {
            usage(format!(
                "--crop wants four integers X0,X1,Y0,Y1, got \"{s}\""
            ))
        })?;
    if v.len() != 4 {
        return Err(usage(format!(
            "--crop wants four integers X0,X1,Y0,Y1, got \"{s}\""
        )));
    }
    Ok(Rect {
        x0: v[0],
        x1: v[1],
        y0: v[2],
        y1: v[3],
    })
}

/// The output's format, from its extension.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Format {
    Png,
    Exr,
}

fn output_format(path: &std::path::Path) -> Result<Format> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(Format::Png),
        Some("exr") => Ok(Format::Exr),
        _ => Err(usage(format!(
            "output {} must end in .png or .exr",
            path.display()
        ))),
    }
}

/// What a scene asks of its output (RIB `Display`, `Exposure`, `Quantize`), when
/// the command line does not say otherwise.
#[derive(Default)]
struct SceneOutput {
    transfer: Option<scanrender::sink::Transfer>,
    quantize: Option<scanrender::scene::Quantize>,
    alpha: bool,
}

/// The sink for `o` writing `path`; a band part or resumable render when asked.
fn make_sink(
    o: &OutputArgs,
    path: &std::path::Path,
    scene: &SceneOutput,
    part: Option<PartInfo>,
    resume: Option<Fingerprint>,
) -> Result<Box<dyn Sink>> {
    Ok(match output_format(path)? {
        Format::Png => {
            // Quantize's "one" picks the depth a RIB asks for: 65535 is 16-bit.
            let asked16 = scene.quantize.is_some_and(|q| q.one > 255.0);
            let bits = o.bit_depth.unwrap_or(if asked16 { 16 } else { 8 });
            let mut s = PngSink::new(path, bits, o.alpha || scene.alpha);
            if let Some(t) = scene.transfer {
                s = s.with_transfer(t);
            }
            if let Some(q) = scene.quantize {
                s = s.with_dither(q.dither);
            }
            if let Some(fp) = resume {
                s = s.resumable(fp);
            }
            Box::new(s)
        }
        Format::Exr => {
            let compression =
                ExrCompression::from_name(&o.exr_compression).expect("clap checked the name");
            let mut s = ExrSink::new(path, o.exr_half, compression);
            if let Some(p) = part {
                s = s.with_part(p);
            }
            if let Some(fp) = resume {
                s = s.resumable(fp);
            }
            Box::new(s)
        }
    })
}

impl RenderArgs {
    /// The scene settings these options override.
    fn overrides(&self) -> Result<Overrides> {
        let coverage = self.coverage.as_deref();
        Ok(Overrides {
            width: self.width,
            height: self.height,
            samples: self.samples,
            hider: self
                .hider
                .as_deref()
                .map(|h| HiderKind::from_name(h).ok_or_else(|| usage(format!("unknown hider {h}"))))
                .transpose()?,
            filter: self
                .filter
                .as_deref()
                .map(|f| FilterKind::from_name(f).expect("clap checked the name")),
            filter_width: self.filter_width,
            seed: self.seed,
            strip_height: self.strip_height,
            no_occlusion_culling: self.no_occlusion_culling,
            shading_rate: self.shading_rate,
            flatness: self.flatness,
            bucket_size: self.bucket_size,
            no_depth_coherence: self.no_depth_coherence,
            no_invisibility_coherence: self.no_invisibility_coherence,
            exact_coverage: coverage
                .map(scanrender::scene::parse_coverage)
                .transpose()
                .map_err(usage)?,
        })
    }
}

fn run_bench(a: BenchArgs) -> Result<()> {
    use scanrender::bench::{self, BenchConfig, Sets};
    if !a.root.join("scenes").is_dir() {
        return Err(usage(format!(
            "bench: {} has no scenes/ folder (run from the repository root, or give --root)",
            a.root.display()
        )));
    }
    let exe = std::env::current_exe().map_err(|e| Error::Render(format!("bench: {e}")))?;
    let cfg = BenchConfig {
        exe,
        out: a.out.unwrap_or_else(|| {
            a.root.join(if a.quick {
                "target/bench-quick"
            } else {
                "docs/benchmarks"
            })
        }),
        cache: a.cache.unwrap_or_else(|| a.root.join("target/bench-cache")),
        root: a.root,
        quick: a.quick,
        repeats: a.repeats.unwrap_or(if a.quick { 1 } else { 3 }).max(1),
        sets: match a.set.as_str() {
            "pareto" => Sets::Pareto,
            "scaling" => Sets::Scaling,
            _ => Sets::All,
        },
        only: a.only,
        curves: a.curve,
        log: |m| eprintln!("{m}"),
    };
    bench::run(&cfg).map(|_| ())
}

fn run_merge(a: MergeArgs) -> Result<()> {
    let path = a
        .out
        .output
        .clone()
        .ok_or_else(|| usage("merge needs -o OUT.png|OUT.exr"))?;
    let mut sink = make_sink(&a.out, &path, &SceneOutput::default(), None, None)?;
    scanrender::merge::merge(&a.parts, sink.as_mut(), a.threads)
}

/// The output file: `-o`, else the scene's (RIB `Display`), with an extension we
/// write (`.png`, or `.exr` for a depth display) put in place of any other.
fn output_path(a: &RenderArgs, scene: &Scene) -> Result<PathBuf> {
    if let Some(p) = &a.out.output {
        return Ok(p.clone());
    }
    let Some(named) = &scene.output.file else {
        return Err(usage(
            "no output file: give -o OUT.png|OUT.exr (the scene names none)",
        ));
    };
    let ext = named
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    Ok(match ext.as_deref() {
        Some("png" | "exr") => named.clone(),
        _ => {
            let p = named.with_extension("png");
            eprintln!(
                "warning: writing {} for the scene's display {} (PNG and OpenEXR are written)",
                p.display(),
                named.display()
            );
            p
        }
    })
}

fn run_envmap(a: EnvmapArgs) -> Result<()> {
    let bad = || {
        usage(format!(
            "--from wants three numbers X,Y,Z, got \"{}\"",
            a.from
        ))
    };
    let v: Vec<f32> = a
        .from
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad())?;
    let [x, y, z] = v[..] else {
        return Err(bad());
    };
    if a.size == 0 || a.size > MAX_IMAGE_SIDE / 6 {
        return Err(usage(format!(
            "--size must be between 1 and {}, got {}",
            MAX_IMAGE_SIDE / 6,
            a.size
        )));
    }
    let registry = scanrender::shading::registry::NodeRegistry::default();
    let mut scene = Scene::load_hiding(&a.scene, &registry, &a.hide)?;
    if let Some(s) = a.samples {
        if s == 0 || s > 4096 {
            return Err(usage(format!(
                "--samples must be between 1 and 4096, got {s}"
            )));
        }
        scene.image.samples = s;
    }
    let path = a
        .out
        .output
        .clone()
        .ok_or_else(|| usage("envmap needs -o OUT.png|OUT.exr"))?;
    let mut sink = make_sink(&a.out, &path, &SceneOutput::default(), None, None)?;
    let opts = RenderOptions {
        threads: a.threads,
        crop: None,
    };
    let stats = scanrender::envmap::render_cube(
        &scene,
        glam::Vec3::new(x, y, z),
        a.size,
        &opts,
        sink.as_mut(),
    )?;
    for s in &stats {
        for w in &s.warnings {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

/// Loads the scene on a pool of the render's `threads` (0: one per core), so
/// that a large patch file is parsed by all of them (`load_teaset`); with one
/// thread, on this one.
fn load_scene(path: &std::path::Path, threads: usize) -> Result<Scene> {
    if threads == 1 {
        return Scene::load(path);
    }
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(|| Scene::load(path)),
        // No workers to be had: the render will say so; loading needs none.
        Err(_) => Scene::load(path),
    }
}

fn run_render(a: RenderArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let mut scene = load_scene(&a.scene, a.threads)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let out_path = output_path(&a, &scene)?;
    let format = output_format(&out_path)?;
    let band = a.band.as_deref().map(Band::parse).transpose()?;
    if band.is_some() && (format != Format::Exr || a.out.exr_half) {
        return Err(usage(
            "--band writes a part for `scanrender merge`, which needs the renderer's float \
             pixels: the output must be .exr, without --exr-half (merge writes PNG or half \
             EXR from it)",
        ));
    }
    a.overrides()?.apply(&mut scene)?;
    let mut crop = a.crop.as_deref().map(parse_crop).transpose()?;
    if crop.is_none() && a.width.is_none() && a.height.is_none() {
        // A RIB CropWindow, unless the command line changes the image.
        crop = scene
            .output
            .crop
            .map(|[x0, x1, y0, y1]| Rect { x0, x1, y0, y1 });
    }
    let fingerprint = (band.is_some() || a.resume).then(|| Fingerprint::of_scene(&scene));
    let (w, h) = (scene.image.width, scene.image.height);
    let mut part = None;
    if let (Some(b), Some(fp)) = (band, fingerprint) {
        let window = scanrender::render::render_window(w, h, crop)?;
        let rect = b.rect(window, scene.render.strip_height)?;
        part = Some(PartInfo {
            fingerprint: fp,
            band: b,
            image: (w, h),
            window,
            rows: (rect.y0 as u32, rect.y1 as u32),
            strip_height: scene.render.strip_height,
        });
        crop = Some(rect);
    }
    let scene_out = SceneOutput {
        transfer: scene
            .output
            .exposure
            .map(|(gain, gamma)| scanrender::sink::Transfer::Gamma { gain, gamma }),
        quantize: scene.output.quantize,
        alpha: scene.output.alpha,
    };
    let mut sink = make_sink(
        &a.out,
        &out_path,
        &scene_out,
        part,
        fingerprint.filter(|_| a.resume),
    )?;
    let load_time = t0.elapsed();

    let opts = RenderOptions {
        threads: a.threads,
        crop,
    };
    let show = !a.quiet && std::io::stderr().is_terminal();
    let mut progress = Progress {
        inner: sink.as_mut(),
        bar: None,
        show,
    };
    if let Some(limit) = a.max_memory {
        let need = scanrender::memory::estimate(
            &scene,
            &opts,
            progress.encoder().map(|e| e.bytes_per_pixel),
        );
        if need > limit {
            return Err(usage(format!(
                "the render needs an estimated {:.1} MB, more than --max-memory {:.1} MB \
                 (fewer --threads, a smaller --strip-height, --bucket-size or --samples \
                 need less)",
                need as f64 / 1e6,
                limit as f64 / 1e6
            )));
        }
    }
    let mut stats = render(&scene, &opts, &mut progress)?;
    stats.t_load = load_time;
    for w in &stats.warnings {
        eprintln!("warning: {w}");
    }
    warn_about(&stats);
    if a.stats {
        eprintln!("{stats}");
        eprintln!("  geometry bytes     {:>14}", scene.geometry_bytes());
        if let Some(peak) = peak_resident_bytes() {
            // The process's own high-water mark (VmHWM): unlike getrusage's
            // ru_maxrss it does not start from the parent's at exec.
            eprintln!("  peak resident bytes {peak:>13}");
        }
        let textures = scene.textures();
        eprintln!(
            "textures           {:>14}  ({} bytes, {} lookups)",
            textures.len(),
            textures.iter().map(|t| t.bytes()).sum::<usize>(),
            textures.iter().map(|t| t.lookups()).sum::<u64>()
        );
        for t in &textures {
            let (w, h) = t.size().unwrap_or((0, 0));
            eprintln!(
                "  {} ({w}×{h}, {:?}): {} bytes, {} lookups",
                t.path.display(),
                t.colorspace,
                t.bytes(),
                t.lookups()
            );
        }
    }
    Ok(())
}

/// One warning for each kind of input the render had to bound or clamp.
fn warn_about(stats: &scanrender::Stats) {
    if let Some(f) = stats.flatness_clamped {
        eprintln!(
            "warning: flatness {f} is below the smallest used; patches were subdivided to {} px",
            scanrender::patchscan::MIN_FLATNESS
        );
    }
    if let Some(r) = stats.shading_rate_clamped {
        eprintln!(
            "warning: shading rate {r} is below the smallest used; diced at {}",
            scanrender::hider::reyes::MIN_SHADING_RATE
        );
    }
    if stats.patch_capped > 0 {
        eprintln!(
            "warning: {} patch pieces reached a subdivision work bound and were drawn unflat",
            stats.patch_capped
        );
    }
    if stats.patch_dropped > 0 {
        eprintln!(
            "warning: {} more such pieces were too large to draw within the work bound and were left out",
            stats.patch_dropped
        );
    }
    if stats.reyes_capped > 0 {
        eprintln!(
            "warning: {} Reyes pieces reached a split depth or work bound and were diced as they were",
            stats.reyes_capped
        );
    }
    if stats.reyes_eye_diced > 0 {
        eprintln!(
            "warning: {} pieces still spanned the eye plane at the eye-split limit; their \
             micropolygons behind it were culled",
            stats.reyes_eye_diced
        );
    }
}

/// Wraps a sink with an indicatif progress bar counting strips.
struct Progress<'a> {
    inner: &'a mut dyn Sink,
    bar: Option<ProgressBar>,
    show: bool,
}

impl Sink for Progress<'_> {
    fn encoder(&self) -> Option<scanrender::sink::StripEncoder> {
        self.inner.encoder()
    }

    fn resume_rows(&self) -> u32 {
        let done = self.inner.resume_rows();
        if let Some(b) = &self.bar {
            b.set_position(u64::from(done));
        }
        done
    }

    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        if self.show {
            let bar = ProgressBar::new(u64::from(info.height));
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] {pos}/{len} rows  {per_sec}  ETA {eta}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            self.bar = Some(bar);
        }
        self.inner.begin(info)
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        let rows = strip.rows;
        self.inner.write_strip(strip)?;
        if let Some(b) = &self.bar {
            b.inc(u64::from(rows));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        self.inner.finish()
    }
}

fn parse_bit_depth(s: &str) -> std::result::Result<u8, String> {
    match s {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err(format!("bit depth must be 8 or 16, got {s}")),
    }
}

/// This process's peak resident set (`VmHWM` of /proc/self/status), bytes; `None`
/// where there is no such file.
fn peak_resident_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: u64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .strip_suffix("kB")?
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}
