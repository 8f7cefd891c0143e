//! RenderMan RIB: the lexer, parser and graphics state on arbitrary bytes (parsed
//! as `render_data/scene.rib`, so `ReadArchive` finds nothing or the bundled data),
//! then, when the input is a scene, a render of it at ≤ 16×12 pixels and 4 samples
//! on one thread by the hider the input's length picks (the quadrics' own dicing
//! and flat pieces are only reached through a render). It must end in an error at a
//! `file:line:col` (or `file:line` for gzip input), or an image of finite pixels.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender::shading::NodeRegistry;
use scanrender::Error;
use scanrender_fuzz::{render_small, scene_path};

fuzz_target!(|data: &[u8]| {
    let path = scene_path().with_file_name("scene.rib");
    let scene = match scanrender::scene::rib::from_bytes(&path, data, &NodeRegistry::default()) {
        Ok(s) => s,
        Err(e) => {
            assert!(
                matches!(e, Error::InputAt { .. } | Error::Input { .. }),
                "not an input error: {e}"
            );
            return;
        }
    };
    render_small(scene, 16, 12, data.len());
});
