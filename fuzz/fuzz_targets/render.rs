//! A whole render of an arbitrary scene at a tiny size: parse, then render with
//! each hider on one thread at most 24×16 pixels and 4 samples. It must end in an
//! image whose pixels are all finite, or an error — no panic, no hang, and (run
//! under `-rss_limit_mb` / an address-space limit, see README.md) no memory
//! exhaustion. Scenes the memory estimate puts over 256 MB are skipped, as
//! `--max-memory` would refuse them.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};
use scanrender_fuzz::scene_path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(mut scene) = Scene::from_toml_str(&scene_path(), text) else {
        return;
    };
    scene.image.width = scene.image.width.min(24);
    scene.image.height = scene.image.height.min(16);
    scene.image.samples = scene.image.samples.min(4);
    // The hider follows from the input's length, so the corpus covers all three
    // while each run costs one render.
    scene.render.hider =
        [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes][data.len() % 3];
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
});
