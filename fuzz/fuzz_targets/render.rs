//! A whole render of an arbitrary scene at a tiny size: parse, then render with
//! each hider on one thread at most 24×16 pixels and 4 samples. It must end in an
//! image whose pixels are all finite, or an error — no panic, no hang, and (run
//! under `-rss_limit_mb` / an address-space limit, see README.md) no memory
//! exhaustion. Scenes the memory estimate puts over 256 MB are skipped, as
//! `--max-memory` would refuse them.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender::Scene;
use scanrender_fuzz::{render_small, scene_path};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scene) = Scene::from_toml_str(&scene_path(), text) else {
        return;
    };
    render_small(scene, 24, 16, data.len());
});
