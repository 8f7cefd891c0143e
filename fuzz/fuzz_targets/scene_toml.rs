//! The TOML scene parser on arbitrary text: it must return a scene or an error,
//! never panic. Files the scene names resolve against `render_data/` (small
//! copies of the bundled data), so `mesh` and `patches` objects are read too.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender_fuzz::scene_path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = scanrender::Scene::from_toml_str(&scene_path(), text);
});
