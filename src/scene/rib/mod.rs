//! RenderMan RIB scene files (RenderMan Interface Specification 3.2, Appendix C):
//! ASCII RIB, optionally gzipped, read into the same [`Scene`] a TOML file gives.
//!
//! ```text
//!  bytes (file, .rib.gz through flate2, or stdin)
//!    │ lexer   tokens with line:col (comments, strings, numbers, arrays over lines)
//!    │ parser  requests: a name and its arguments, read against its signature
//!    ▼
//!  requests ── the graphics state (options; attributes and transforms on a stack;
//!    │         named coordinate systems, lights, object definitions)
//!    │ prims   polygons, patches and patch meshes, quadrics → objects in world space
//!    ▼
//!  Scene: the camera from the transform at WorldBegin (RenderMan's left-handed
//!  camera space, z forward, becomes ours by negating z), materials from the
//!  library shaders of the names asked for, lights with their points in world space
//! ```
//!
//! Errors are `file:line:col: what is wrong` (exit code 2); requests that are
//! unknown or not supported are warned once each, with their line, and the render
//! goes on without them where that is safe. What is supported, and how it differs
//! from the specification, is listed in `docs/rib.md`.

pub mod lexer;
pub mod params;
pub mod parser;
mod prims;
mod requests;

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::shading::NodeRegistry;
use crate::Scene;

/// Largest RIB input read (after decompression): 1 GiB.
pub const MAX_RIB_BYTES: u64 = 1 << 30;

/// Does `path` name a RIB file (`.rib`, `.rib.gz`, any case) or standard input (`-`)?
pub fn is_rib_path(path: &Path) -> bool {
    if path == Path::new("-") {
        return true;
    }
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    name.ends_with(".rib") || name.ends_with(".rib.gz")
}

/// Reads a RIB scene from a file, or from standard input for `-` (relative names
/// then resolve against the current folder).
pub fn load(path: &Path, registry: &NodeRegistry) -> Result<Scene> {
    let bytes = read_input(path)?;
    let shown = if path == Path::new("-") {
        Path::new("<stdin>")
    } else {
        path
    };
    from_bytes(shown, &bytes, registry)
}

/// Parses RIB text (or gzipped RIB) as if read from `path`.
pub fn from_bytes(path: &Path, bytes: &[u8], registry: &NodeRegistry) -> Result<Scene> {
    let bytes = gunzip_if_needed(path, bytes)?;
    let dir = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let mut rib = requests::Rib::new(path, &dir, registry);
    rib.run(path, &bytes)?;
    rib.finish()
}

/// The file's bytes (or standard input's), at most [`MAX_RIB_BYTES`], from a
/// regular file only (a FIFO or a device would block or never end).
fn read_input(path: &Path) -> Result<Vec<u8>> {
    let usage =
        |e: std::io::Error| Error::Usage(format!("cannot read scene file {}: {e}", path.display()));
    let mut bytes = Vec::new();
    if path == Path::new("-") {
        std::io::stdin()
            .lock()
            .take(MAX_RIB_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(usage)?;
    } else {
        bytes = read_file(path).map_err(usage)?;
    }
    if bytes.len() as u64 > MAX_RIB_BYTES {
        return Err(Error::Usage(format!(
            "scene file {} is larger than {} bytes",
            path.display(),
            MAX_RIB_BYTES
        )));
    }
    Ok(bytes)
}

/// A regular file's bytes, at most [`MAX_RIB_BYTES`] + 1 of them.
pub(crate) fn read_file(path: &Path) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(MAX_RIB_BYTES + 1)
        .read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// Decompresses gzip data (by its magic number, whatever the name), bounded by
/// [`MAX_RIB_BYTES`].
fn gunzip_if_needed<'a>(path: &Path, bytes: &'a [u8]) -> Result<std::borrow::Cow<'a, [u8]>> {
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok(std::borrow::Cow::Borrowed(bytes));
    }
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(MAX_RIB_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| Error::input(path, 1, format!("cannot decompress gzipped RIB: {e}")))?;
    if out.len() as u64 > MAX_RIB_BYTES {
        return Err(Error::input(
            path,
            1,
            format!("gzipped RIB decompresses to more than {MAX_RIB_BYTES} bytes"),
        ));
    }
    Ok(std::borrow::Cow::Owned(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rib_names_and_gzip() {
        assert!(is_rib_path(Path::new("a/b.rib")));
        assert!(is_rib_path(Path::new("B.RIB.gz")));
        assert!(is_rib_path(Path::new("-")));
        assert!(!is_rib_path(Path::new("a.toml")));
        let text = b"Format 8 6 1\nWorldBegin\nWorldEnd\n";
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, text).unwrap();
        let gz = gz.finish().unwrap();
        let s = from_bytes(Path::new("x.rib.gz"), &gz, &NodeRegistry::default()).unwrap();
        assert_eq!((s.image.width, s.image.height), (8, 6));
        let e = from_bytes(
            Path::new("x.rib.gz"),
            &gz[..gz.len() / 2],
            &NodeRegistry::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("decompress"), "{e}");
    }
}
