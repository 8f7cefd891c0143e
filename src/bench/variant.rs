//! Edited copies of a scene file, written outside the repository.
//!
//! Some swept settings live in the scene rather than on the command line — the
//! filter a texture node names — and the scaling curves render generated geometry
//! in a bundled scene's setting. A variant is the scene's TOML with the edit made,
//! every relative string that names an existing file beside the original made
//! absolute (so meshes, patch files, textures and shader files still resolve), and
//! is written under the bench's cache folder.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Node types whose `filter` parameter is a texture filter.
const TEXTURE_NODES: &[&str] = &["texture", "ftexture", "environment"];

/// Reads `scene` as a TOML table.
pub fn read(scene: &Path) -> Result<toml::Table> {
    let text = std::fs::read_to_string(scene).map_err(|e| Error::io(scene, e))?;
    text.parse::<toml::Table>()
        .map_err(|e| Error::Render(format!("{}: {e}", scene.display())))
}

/// Writes `table`, a copy of `scene` with edits, as `dir/name.toml`.
pub fn write(scene: &Path, mut table: toml::Table, dir: &Path, name: &str) -> Result<PathBuf> {
    let base = scene.parent().unwrap_or(Path::new("."));
    let base = std::fs::canonicalize(base).map_err(|e| Error::io(base, e))?;
    for v in table.iter_mut().map(|(_, v)| v) {
        absolutise(v, &base);
    }
    let text = toml::to_string(&table)
        .map_err(|e| Error::Render(format!("bench: writing a scene variant: {e}")))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let out = dir.join(format!("{name}.toml"));
    std::fs::write(&out, text).map_err(|e| Error::io(&out, e))?;
    Ok(out)
}

fn absolutise(v: &mut toml::Value, base: &Path) {
    match v {
        toml::Value::String(s) => {
            let p = Path::new(s.as_str());
            if p.is_relative() && base.join(p).is_file() {
                *s = base.join(p).to_string_lossy().into_owned();
            }
        }
        toml::Value::Array(a) => a.iter_mut().for_each(|v| absolutise(v, base)),
        toml::Value::Table(t) => t
            .iter_mut()
            .map(|(_, v)| v)
            .for_each(|v| absolutise(v, base)),
        _ => {}
    }
}

/// Every texture node of the scene's shade trees (inline `nodes` tables of
/// materials, lights, displacements and the atmosphere).
fn texture_nodes(v: &mut toml::Value, f: &mut dyn FnMut(&mut toml::Table)) {
    match v {
        toml::Value::Table(t) => {
            let is_tex = t
                .get("type")
                .and_then(|ty| ty.as_str())
                .is_some_and(|ty| TEXTURE_NODES.contains(&ty));
            if is_tex {
                f(t);
            }
            t.iter_mut()
                .map(|(_, v)| v)
                .for_each(|v| texture_nodes(v, f));
        }
        toml::Value::Array(a) => a.iter_mut().for_each(|v| texture_nodes(v, f)),
        _ => {}
    }
}

/// Sets the filter of every texture look-up written in the scene; returns how many.
pub fn set_texture_filter(table: &mut toml::Table, filter: &str) -> usize {
    let mut n = 0;
    for v in table.iter_mut().map(|(_, v)| v) {
        texture_nodes(v, &mut |t| {
            t.insert("filter".into(), toml::Value::String(filter.into()));
            n += 1;
        });
    }
    n
}

/// The filters the scene's texture nodes name (the default filter's name for a node
/// that names none), each once.
pub fn texture_filters(table: &toml::Table) -> Vec<String> {
    let mut t = table.clone();
    let mut out: Vec<String> = Vec::new();
    for v in t.iter_mut().map(|(_, v)| v) {
        texture_nodes(v, &mut |node| {
            let f = node
                .get("filter")
                .and_then(|f| f.as_str())
                .map(str::to_string)
                .unwrap_or_else(|| default_filter_name().to_string());
            if !out.contains(&f) {
                out.push(f);
            }
        });
    }
    out
}

fn default_filter_name() -> &'static str {
    use crate::shading::texture::{Filter, DEFAULT_FILTER};
    let i = [
        Filter::Point,
        Filter::Bilinear,
        Filter::Trilinear,
        Filter::Sat,
        Filter::Ewa,
    ]
    .iter()
    .position(|&f| f == DEFAULT_FILTER)
    .expect("a listed filter");
    Filter::NAMES[i]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texture_filters_are_rewritten_and_paths_made_absolute() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("t.png"), b"x").unwrap();
        let scene = dir.path().join("s.toml");
        std::fs::write(
            &scene,
            r#"
[[material]]
name = "m"
output = "out"
[material.nodes]
c = { type = "texture", file = "t.png", filter = "ewa" }
d = { type = "ftexture", file = "t.png" }
out = { type = "surface", Ci = "c" }
"#,
        )
        .unwrap();
        let mut t = read(&scene).unwrap();
        assert_eq!(texture_filters(&t), vec!["ewa", default_filter_name()]);
        assert_eq!(set_texture_filter(&mut t, "point"), 2);
        assert_eq!(texture_filters(&t), vec!["point"]);
        let out = write(&scene, t, &dir.path().join("v"), "variant").unwrap();
        let back = read(&out).unwrap();
        let file = back["material"][0]["nodes"]["c"]["file"].as_str().unwrap();
        assert!(
            Path::new(file).is_absolute() && Path::new(file).is_file(),
            "{file}"
        );
        assert_eq!(back["material"][0]["name"].as_str(), Some("m"));
    }
}
