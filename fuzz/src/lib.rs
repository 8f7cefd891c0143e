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

/// Renders `scene` at most `max_w`×`max_h` pixels and 4 samples on one thread, by
/// the hider `pick` selects (the targets pass the input's length, so the corpus
/// covers all three hiders while each run costs one render). Scenes the memory
/// estimate puts over 256 MB are skipped, as `--max-memory` would refuse them. A
/// render that succeeds must give finite pixels, one per pixel of the image.
pub fn render_small(mut scene: scanrender::Scene, max_w: u32, max_h: u32, pick: usize) {
    use scanrender::scene::HiderKind;
    use scanrender::sink::MemorySink;
    use scanrender::{render, RenderOptions};
    scene.image.width = scene.image.width.min(max_w);
    scene.image.height = scene.image.height.min(max_h);
    scene.image.samples = scene.image.samples.min(4);
    scene.render.hider = [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes][pick % 3];
    if scene.render.hider != HiderKind::Scanline {
        scene.render.exact_coverage = false;
    }
    let opts = RenderOptions {
        threads: 1,
        crop: None,
    };
    if scanrender::memory::estimate(&scene, &opts, None) > 256 << 20 {
        return;
    }
    let mut sink = MemorySink::default();
    if render(&scene, &opts, &mut sink).is_ok() {
        assert!(
            sink.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())),
            "non-finite pixel"
        );
        assert_eq!(sink.rgba.len(), (sink.width * sink.height) as usize);
    }
}
