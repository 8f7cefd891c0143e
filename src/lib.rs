//! # scanrender
//!
//! A renderer for very large, clean images of polygonal and curved models on
//! ordinary CPUs, after the classic visible-surface literature (Foley, van Dam,
//! Feiner & Hughes, *Computer Graphics: Principles and Practice*, ch. 15–16).
//!
//! The data flow, one module per stage, is one-directional:
//!
//! ```text
//! scene file ─▶ scene::Scene ─▶ strip_bins ──────▶ render (strip scheduler)
//!   (TOML)      world space      triangles binned    │ per strip: a sorted
//!                                by first strip      │ screen::PrimTable
//!                                                    ▼ per tile
//!                                         hider::Hider ─▶ film::SampleBuffer
//!                                   (visibility, then    (colour, alpha, depth
//!                                    shading::shade)      per sample)
//!                                                           │ film::filter_tile
//!                                                           ▼
//!                                                     film::Strip ─▶ sink::Sink
//!                                                                    (PNG, EXR, yours)
//! ```
//!
//! Only the strips in flight are resident, so the image size is bounded by disk,
//! not memory. Sample positions are a pure function of (pixel, sample index, seed)
//! ([`sampler`]), which makes every pixel independent of threads, strip height and
//! tile size: renders are bit-identical under any of them.
//!
//! ## Library use
//!
//! ```no_run
//! use scanrender::{render, RenderOptions, Scene, sink::MemorySink};
//! let scene = Scene::load(std::path::Path::new("scenes/bunny.toml"))?;
//! let mut sink = MemorySink::default();
//! let stats = render(&scene, &RenderOptions::default(), &mut sink)?;
//! println!("{} × {} pixels, {} samples", sink.width, sink.height, stats.samples);
//! # Ok::<(), scanrender::Error>(())
//! ```

// Numeric kernels index several parallel arrays with one counter on purpose.
#![allow(clippy::needless_range_loop)]

pub mod band;
pub mod bench;
pub mod camera;
pub mod caps;
pub mod envmap;
pub mod error;
pub mod film;
pub mod filter;
pub mod fingerprint;
pub mod geometry;
pub mod hider;
pub mod memory;
pub mod merge;
pub mod overrides;
pub mod patchscan;
pub(crate) mod pool;
pub mod quadric_mesh;
pub mod raster;
pub mod ray;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod screen;
pub mod shading;
pub mod shadows;
pub mod sink;
pub mod stats;
pub mod strip_bins;

pub use error::{Error, Result};
pub use render::{render, RenderOptions};
pub use scene::Scene;
pub use stats::Stats;
