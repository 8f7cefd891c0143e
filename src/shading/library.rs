//! The shipped shader library: graph files in `shaders/`, embedded in the binary
//! and loaded exactly like a user's graph file.

use std::path::Path;

use super::graph::{parse_graph_file, Graph};
use crate::error::{Error, Result};

macro_rules! shaders {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../shaders/", $name, ".toml")))),*]
    };
}

/// (name, file text) of every library shader.
pub static LIBRARY: &[(&str, &str)] = shaders![
    "constant",
    "matte",
    "plastic",
    "metal",
    "defaultsurface",
    "checker",
    "phong",
    "blinn",
    "cooktorrance",
    "copper",
    "paintedplastic",
    "shinymetal",
    "mtl",
    "glass",
    "ambient",
    "distant",
    "point",
    "spot",
    "ambientlight",
    "distantlight",
    "pointlight",
    "spotlight",
    "depthcue",
    "fog",
];

/// The library shader `name`, parsed (`None` if there is none).
pub fn graph(name: &str) -> Option<Result<Graph>> {
    let (_, text) = LIBRARY.iter().find(|(n, _)| *n == name)?;
    let path = format!("shaders/{name}.toml");
    Some(parse_graph_file(Path::new(&path), text))
}

/// Whether `path` names a library shader (as its graphs' locations do).
pub fn is_library(path: &Path) -> bool {
    path.parent() == Some(Path::new("shaders"))
        && path
            .file_stem()
            .and_then(|s| s.to_str())
            .is_some_and(|s| LIBRARY.iter().any(|(n, _)| *n == s))
}

/// Names of the library's shaders, for error messages.
pub fn names() -> Vec<&'static str> {
    LIBRARY.iter().map(|(n, _)| *n).collect()
}

/// Loads a shader by library name, or from a file when the name ends in `.toml`
/// (relative to `dir`).
pub fn load(name: &str, dir: &Path) -> Result<Graph> {
    if let Some(path) = super::graph::shader_path(dir, name) {
        let text = crate::scene::input::read_text(&path).map_err(|e| match e {
            Error::Input { .. } => e,
            other => Error::Usage(format!(
                "cannot read shader file {}: {other}",
                path.display()
            )),
        })?;
        return parse_graph_file(&path, &text);
    }
    graph(name).unwrap_or_else(|| {
        Err(Error::Usage(format!(
            "unknown shader \"{name}\" (library: {}; or a file ending in .toml)",
            names().join(", ")
        )))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::{compile::compile, NodeRegistry};

    #[test]
    fn every_library_shader_compiles_with_its_defaults() {
        for (name, _) in LIBRARY {
            let g = graph(name)
                .unwrap()
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            compile(&g, &[], &NodeRegistry::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}
