//! RenderMan RIB: the lexer, parser and graphics state on arbitrary bytes (parsed
//! as `render_data/scene.rib`, so `ReadArchive` finds nothing or the bundled data),
//! then, when the input is a scene, a render of it at ≤ 16×12 pixels and 4 samples
//! on one thread by the hider the input's length picks (the quadrics' own dicing
//! and flat pieces are only reached through a render). It must end in an error at a
//! `file:line:col` (or `file:line` for gzip input), or an image of finite pixels.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender::scene::HiderKind;
use scanrender::shading::NodeRegistry;
use scanrender::sink::MemorySink;
use scanrender::{render, Error, RenderOptions};
use scanrender_fuzz::scene_path;

fuzz_target!(|data: &[u8]| {
    let path = scene_path().with_file_name("scene.rib");
    let mut scene = match scanrender::scene::rib::from_bytes(&path, data, &NodeRegistry::default())
    {
        Ok(s) => s,
        Err(e) => {
            assert!(
                matches!(e, Error::InputAt { .. } | Error::Input { .. }),
                "not an input error: {e}"
            );
            return;
        }
    };
    scene.image.width = scene.image.width.min(16);
    scene.image.height = scene.image.height.min(12);
    scene.image.samples = scene.image.samples.min(4);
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
    }
});
