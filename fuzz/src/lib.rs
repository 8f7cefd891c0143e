//! Helpers shared by the fuzz targets.

use std::path::PathBuf;

/// The path scene text is parsed as: in `render_data/`, which holds small copies
/// of the bundled data files (`data/teapot`, `data/bunny-lowres.obj`, …), so
/// scenes that name them load real geometry.
pub fn scene_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("render_data")
        .join("scene.toml")
}
