//! OBJ and MTL reading: the input is an OBJ, optionally followed by a line
//! `#MTL` and the text every `mtllib` in it resolves to. Loading must return
//! meshes or a `file:line` error, never panic; a mesh it returns is valid.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let (obj, mtl) = match find(data, b"\n#MTL\n") {
        Some(i) => (&data[..i + 1], Some(data[i + 6..].to_vec())),
        None => (data, None),
    };
    match scanrender::scene::parse_obj(Path::new("f.obj"), obj, &|_| mtl.clone()) {
        Ok(parts) => {
            for (mesh, _) in parts {
                mesh.validate().expect("a loaded mesh is valid");
            }
        }
        // Bad input is an input error at a line (of the OBJ or its MTL).
        Err(e) => assert!(
            matches!(e, scanrender::Error::Input { line, .. } if line >= 1),
            "{e}"
        ),
    }
});

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}
