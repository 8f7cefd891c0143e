//! Errors. Every error a user can cause names the file and line it came from
//! (`scene.toml:12: unknown object type "meshh"`), so the CLI can print it as is.

use std::path::{Path, PathBuf};

/// Everything that can go wrong, split by who is to blame: the input (exit code 2)
/// or the machine (exit code 1).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input at a known place: a scene, OBJ or patch file.
    #[error("{}:{line}: {msg}", file.display())]
    Input {
        file: PathBuf,
        line: usize,
        msg: String,
    },
    /// Bad input at a known line and column (RIB files: `file:line:col`).
    #[error("{}:{line}:{col}: {msg}", file.display())]
    InputAt {
        file: PathBuf,
        line: usize,
        col: usize,
        msg: String,
    },
    /// Bad command-line usage or option combination.
    #[error("{0}")]
    Usage(String),
    /// An I/O failure while reading input or writing output.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A failure while rendering or encoding (not the user's fault).
    #[error("render failed: {0}")]
    Render(String),
}

impl Error {
    /// Builds an input error at `line` (1-based) of `file`.
    pub fn input(file: &Path, line: usize, msg: impl Into<String>) -> Self {
        Error::Input {
            file: file.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }

    /// Builds an input error at a byte offset of `text` (the contents of `file`).
    pub fn at_offset(file: &Path, text: &str, offset: usize, msg: impl Into<String>) -> Self {
        Self::input(file, line_of(text, offset), msg)
    }

    /// Builds an input error at `line`:`col` (both 1-based) of `file`.
    pub fn input_at(file: &Path, line: usize, col: usize, msg: impl Into<String>) -> Self {
        Error::InputAt {
            file: file.to_path_buf(),
            line,
            col,
            msg: msg.into(),
        }
    }

    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// Process exit code: 2 for input/usage errors, 1 for everything else.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input { .. } | Error::InputAt { .. } | Error::Usage(_) => 2,
            Error::Io { .. } | Error::Render(_) => 1,
        }
    }
}

/// 1-based line number of byte `offset` in `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
