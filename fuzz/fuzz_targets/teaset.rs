//! Newell's teaset patch format on arbitrary text: patches or a `file:line`
//! error, never a panic, and never an allocation the text cannot justify.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Err(e) = scanrender::scene::parse_teaset(Path::new("t"), &text) {
        assert!(e.to_string().starts_with("t:"), "{e}");
    }
});
