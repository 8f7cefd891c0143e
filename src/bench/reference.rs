//! Converged references, rendered once and cached by a hash of what they depend on.
//!
//! A scene's reference is the same scene and reconstruction filter rendered as close
//! to the exact image as this renderer gets: the reference hider (a per-sample
//! z-buffer that shades every sample), many samples per pixel, patches subdivided
//! to 0.05 px and textures point-sampled (so that the samples integrate the texture
//! over the pixel: the exact box-filtered texture, Foley Fig. 17.12's ideal).
//! Settings that change only how a render approaches that image (hider, samples,
//! shading rate, flatness, coverage mode, texture filter) are measured against it;
//! a different reconstruction filter is a different image and gets its own
//! reference.
//!
//! The cache key is a BLAKE3 hash of the reference scene's fingerprint (every value
//! that decides its pixels, texture contents included: [`crate::fingerprint`]) and
//! of the `scanrender` executable itself, so a changed scene, setting or renderer
//! never reuses a stale reference.

use std::path::{Path, PathBuf};

use super::child::Runner;
use super::sweep::BenchScene;
use crate::error::{Error, Result};
use crate::fingerprint::Fingerprint;
use crate::overrides::Overrides;
use crate::scene::{HiderKind, Scene};

/// Patch flatness of references, pixels.
pub const FLATNESS: f32 = 0.05;

/// The reference settings for a render with `o` (its size and filter kept).
pub fn overrides(scene: &BenchScene, o: &Overrides) -> Overrides {
    Overrides {
        width: o.width,
        height: o.height,
        hider: Some(HiderKind::Reference),
        samples: Some(scene.reference_samples),
        flatness: Some(FLATNESS),
        filter: o.filter,
        filter_width: o.filter_width,
        ..Overrides::default()
    }
}

/// Where references live, and how to make them.
pub struct Cache {
    pub dir: PathBuf,
    /// BLAKE3 of the executable the renders run.
    exe_hash: [u8; 32],
}

impl Cache {
    pub fn new(dir: &Path, runner: &Runner) -> Result<Cache> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let mut h = blake3::Hasher::new();
        let f = std::fs::File::open(&runner.exe).map_err(|e| Error::io(&runner.exe, e))?;
        h.update_reader(f).map_err(|e| Error::io(&runner.exe, e))?;
        Ok(Cache {
            dir: dir.to_path_buf(),
            exe_hash: *h.finalize().as_bytes(),
        })
    }

    /// The cached reference of `scene_file` (a bundled scene or a variant of it)
    /// rendered with `o`, rendering it first if it is not there. Returns its path
    /// and whether it was rendered now.
    pub fn get(
        &self,
        runner: &Runner,
        name: &str,
        scene_file: &Path,
        o: &Overrides,
    ) -> Result<(PathBuf, bool)> {
        let mut scene = Scene::load(scene_file)?;
        o.apply(&mut scene)?;
        let key = Fingerprint::of_scene(&scene)
            .with(&self.exe_hash)
            .with(b"bench reference png16 v1");
        let path = self.dir.join(format!("{name}-{}.png", &key.to_hex()[..20]));
        if path.is_file() {
            return Ok((path, false));
        }
        let mut args = o.to_args();
        args.extend(["--bit-depth".into(), "16".into()]);
        // The render writes NAME.partial and renames it when complete, so a cached
        // file is always a whole one.
        runner.render(scene_file, &path, &args)?;
        Ok((path, true))
    }
}
