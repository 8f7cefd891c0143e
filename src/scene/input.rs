//! Reading input files without trusting them: only regular files are opened (a
//! device such as `/dev/zero`, a FIFO or a directory would be read until memory runs
//! out, or block forever in `open`), never more than the file's size, and text is
//! checked as UTF-8 with the line of the first bad byte.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// Largest input file read whole (scene, teaset and MTL files; 256 MiB): far beyond any real
/// one, and small enough that reading it cannot exhaust memory by itself. OBJ files
/// are streamed and have no such limit.
pub const MAX_TEXT_BYTES: u64 = 1 << 28;

/// Opens `path` for reading if it is a regular file (following symbolic links).
/// The check comes first, so a FIFO is never opened (that would block).
pub fn open_regular(path: &Path) -> Result<(File, u64)> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a device, FIFO or socket)"
        };
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("is {kind}")),
        ));
    }
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Ok((file, meta.len()))
}

/// Refuses a file of `len` bytes if it is over [`MAX_TEXT_BYTES`].
pub fn check_text_size(path: &Path, len: u64) -> Result<()> {
    if len > MAX_TEXT_BYTES {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("is {len} bytes, more than the {MAX_TEXT_BYTES} read whole"),
            ),
        ));
    }
    Ok(())
}

/// The error for a file that turned out longer than [`MAX_TEXT_BYTES`] while it
/// was read (its size was checked first).
pub fn grew_error(path: &Path) -> Error {
    Error::io(
        path,
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "grew while being read"),
    )
}

/// Reads a regular file of at most [`MAX_TEXT_BYTES`] as UTF-8 text. Invalid UTF-8
/// is an input error at the line holding the first bad byte.
pub fn read_text(path: &Path) -> Result<String> {
    let (file, len) = open_regular(path)?;
    check_text_size(path, len)?;
    let mut bytes = Vec::with_capacity(len as usize);
    // Bounded even if the file grows while it is read.
    file.take(MAX_TEXT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > MAX_TEXT_BYTES {
        return Err(grew_error(path));
    }
    text_of(path, bytes)
}

/// `bytes` as UTF-8, or an input error at the line of the first invalid byte.
pub fn text_of(path: &Path, bytes: Vec<u8>) -> Result<String> {
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = bytes_line(e.as_bytes(), at);
        Error::input(
            path,
            line,
            format!("invalid UTF-8 (byte {at} of the file); text files must be UTF-8"),
        )
    })
}

/// 1-based line of byte `offset` in `bytes`.
pub fn bytes_line(bytes: &[u8], offset: usize) -> usize {
    bytes[..offset.min(bytes.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_regular_files_are_refused_and_bad_utf8_has_a_line() {
        let e = read_text(Path::new("/dev/null")).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        let e = read_text(Path::new("/")).unwrap_err().to_string();
        assert!(e.contains("directory"), "{e}");
        let e = text_of(Path::new("f"), b"a\nb\n\xffc".to_vec())
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f:3: invalid UTF-8"), "{e}");
    }
}
