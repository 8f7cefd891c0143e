//! Settings a render command may override on top of its scene file.
//!
//! One struct for the `render` subcommand and the benchmark driver ([`crate::bench`]),
//! which runs renders as child processes and must know the scene *as rendered* (to
//! fingerprint its cached references): both apply the same checks here, and
//! [`Overrides::to_args`] spells the same settings as `render` options.

use crate::error::{Error, Result};
use crate::filter::FilterKind;
use crate::scene::{HiderKind, Scene, MAX_IMAGE_SIDE};

/// Command-line overrides of a scene's settings; `None` / `false` keep the scene's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub samples: Option<u32>,
    pub hider: Option<HiderKind>,
    pub filter: Option<FilterKind>,
    pub filter_width: Option<f32>,
    pub seed: Option<u64>,
    pub strip_height: Option<u32>,
    pub no_occlusion_culling: bool,
    /// The render's shading rate and every object's (a global override, as in
    /// RenderMan).
    pub shading_rate: Option<f32>,
    /// Patch flatness tolerance, pixels.
    pub flatness: Option<f32>,
    pub bucket_size: Option<u32>,
    pub no_depth_coherence: bool,
    pub no_invisibility_coherence: bool,
    /// Exact horizontal coverage (`true`) or jittered point samples.
    pub exact_coverage: Option<bool>,
}

fn usage(msg: String) -> Error {
    Error::Usage(msg)
}

impl Overrides {
    /// Checks every value and applies it to `scene`.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        let side = |v: u32, what: &str| {
            if v == 0 || v > MAX_IMAGE_SIDE {
                Err(usage(format!(
                    "--{what} must be between 1 and {MAX_IMAGE_SIDE}, got {v}"
                )))
            } else {
                Ok(v)
            }
        };
        if let Some(w) = self.width {
            scene.image.width = side(w, "width")?;
        }
        if let Some(h) = self.height {
            scene.image.height = side(h, "height")?;
        }
        if let Some(s) = self.samples {
            if s == 0 || s > 4096 {
                return Err(usage(format!(
                    "--samples must be between 1 and 4096, got {s}"
                )));
            }
            scene.image.samples = s;
        }
        if let Some(h) = self.hider {
            scene.render.hider = h;
        }
        if let Some(f) = self.filter {
            scene.image.filter = f;
        }
        if let Some(w) = self.filter_width {
            if !(w > 0.0 && w <= 32.0) {
                return Err(usage(format!("--filter-width must be in (0, 32], got {w}")));
            }
            scene.image.filter_width = w;
        }
        if let Some(s) = self.seed {
            scene.image.seed = s;
        }
        if let Some(h) = self.strip_height {
            if h == 0 {
                return Err(usage("--strip-height must be at least 1".into()));
            }
            scene.render.strip_height = h;
        }
        if self.no_occlusion_culling {
            scene.render.occlusion_culling = false;
        }
        if let Some(r) = self.shading_rate {
            if !(r > 0.0 && r.is_finite()) {
                return Err(usage(format!("--shading-rate must be > 0, got {r}")));
            }
            // A command-line override is global, as in RenderMan: it replaces every
            // object's own rate too.
            scene.render.shading_rate = r;
            for o in &mut scene.objects {
                o.shading_rate = None;
            }
        }
        if let Some(f) = self.flatness {
            if !(f > 0.0 && f.is_finite()) {
                return Err(usage(format!("--flatness must be > 0, got {f}")));
            }
            scene.render.flatness = f;
        }
        if let Some(b) = self.bucket_size {
            if b == 0 || b > 4096 {
                return Err(usage(format!("--bucket-size must be in 1..=4096, got {b}")));
            }
            scene.render.bucket_size = Some(b);
        }
        if self.no_depth_coherence {
            scene.render.depth_coherence = false;
        }
        if self.no_invisibility_coherence {
            scene.render.invisibility_coherence = false;
        }
        if let Some(c) = self.exact_coverage {
            scene.render.exact_coverage = c;
        }
        if scene.render.exact_coverage && scene.render.hider != HiderKind::Scanline {
            return Err(usage("exact coverage needs the scanline hider".into()));
        }
        Ok(())
    }

    /// The same settings as `scanrender render` options.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        let mut opt = |name: &str, v: Option<String>| {
            if let Some(v) = v {
                a.push(format!("--{name}"));
                a.push(v);
            }
        };
        opt("width", self.width.map(|v| v.to_string()));
        opt("height", self.height.map(|v| v.to_string()));
        opt("samples", self.samples.map(|v| v.to_string()));
        opt("hider", self.hider.map(|h| h.name().to_string()));
        opt("filter", self.filter.map(|f| f.name().to_string()));
        opt("filter-width", self.filter_width.map(|v| v.to_string()));
        opt("seed", self.seed.map(|v| v.to_string()));
        opt("strip-height", self.strip_height.map(|v| v.to_string()));
        opt("shading-rate", self.shading_rate.map(|v| v.to_string()));
        opt("flatness", self.flatness.map(|v| v.to_string()));
        opt("bucket-size", self.bucket_size.map(|v| v.to_string()));
        opt(
            "coverage",
            self.exact_coverage
                .map(|e| if e { "exact" } else { "jittered" }.to_string()),
        );
        for (on, flag) in [
            (self.no_occlusion_culling, "--no-occlusion-culling"),
            (self.no_depth_coherence, "--no-depth-coherence"),
            (
                self.no_invisibility_coherence,
                "--no-invisibility-coherence",
            ),
        ] {
            if on {
                a.push(flag.to_string());
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn args_name_every_setting() {
        let o = Overrides {
            width: Some(10),
            height: Some(20),
            samples: Some(16),
            hider: Some(HiderKind::Reyes),
            filter: Some(FilterKind::CatmullRom),
            filter_width: Some(3.5),
            seed: Some(7),
            strip_height: Some(8),
            no_occlusion_culling: true,
            shading_rate: Some(0.25),
            flatness: Some(0.1),
            bucket_size: Some(32),
            no_depth_coherence: true,
            no_invisibility_coherence: true,
            exact_coverage: Some(false),
        };
        let a = o.to_args().join(" ");
        assert_eq!(
            a,
            "--width 10 --height 20 --samples 16 --hider reyes --filter catmull-rom \
             --filter-width 3.5 --seed 7 --strip-height 8 --shading-rate 0.25 --flatness 0.1 \
             --bucket-size 32 --coverage jittered --no-occlusion-culling --no-depth-coherence \
             --no-invisibility-coherence"
        );
        assert!(Overrides::default().to_args().is_empty());
    }
}
