//! Shade trees as written: named nodes with typed inputs, parameters and an output
//! node (Cook, "Shade Trees", SIGGRAPH 1984), parsed from TOML. The syntax is in
//! `docs/shading.md`.
//!
//! A graph comes from a shader file (`shaders/plastic.toml`, or a user's file named
//! by a scene) or inline in a scene's `[[material]]` / `[[light]]` table. Both use
//! the same node tables:
//!
//! ```toml
//! [[node]]                  # [[material.node]] inline in a scene
//! name = "spec"
//! type = "specular"
//! N = "Nf"                  # another node's output, a parameter or a global
//! V = "V"
//! roughness = 0.1           # a constant
//! ```
//!
//! Everything is kept with its file and line, so the compiler's errors can point at
//! the node and input at fault.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer};
use toml::Spanned;

use super::types::ShaderKind;
use crate::error::{line_of, Error};

/// A place in a file, for error messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Loc {
    pub file: Arc<Path>,
    pub line: usize,
}

impl Loc {
    pub fn new(file: &Arc<Path>, text: &str, offset: usize) -> Loc {
        Loc {
            file: file.clone(),
            line: line_of(text, offset),
        }
    }

    pub fn err(&self, msg: impl Into<String>) -> Error {
        Error::input(&self.file, self.line, msg)
    }
}

impl fmt::Display for Loc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// An input as written: a number, a string (a reference to a node, parameter or
/// global — or, for a string input, a literal), or a list (a triple constant, or the
/// elements of a list input).
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    Num(f64),
    Str(String),
    List(Vec<Input>),
}

impl Input {
    /// From a TOML value; `None` for what no input can be (booleans, tables, dates).
    pub fn from_toml(v: &toml::Value) -> Option<Input> {
        Some(match v {
            toml::Value::Integer(i) => Input::Num(*i as f64),
            toml::Value::Float(f) => Input::Num(*f),
            toml::Value::String(s) => Input::Str(s.clone()),
            toml::Value::Array(a) => {
                Input::List(a.iter().map(Input::from_toml).collect::<Option<Vec<_>>>()?)
            }
            _ => return None,
        })
    }

    /// A short description for error messages.
    pub fn describe(&self) -> String {
        match self {
            Input::Num(x) => format!("{x}"),
            Input::Str(s) => format!("\"{s}\""),
            Input::List(l) => format!("a list of {}", l.len()),
        }
    }
}

/// One node.
#[derive(Clone, Debug)]
pub struct Node {
    pub name: String,
    /// The node type (`"specular"`, `"mix"`, a registered type…).
    pub ty: String,
    pub inputs: Vec<(String, Input, Loc)>,
    pub loc: Loc,
}

/// A parameter declared by a shader file, with its default (overridable per
/// material or light).
#[derive(Clone, Debug)]
pub struct Param {
    pub name: String,
    /// `None`: inferred from the default (number → float, 3 numbers → color,
    /// string → string).
    pub ty: Option<super::types::ShaderType>,
    pub default: Input,
    pub loc: Loc,
}

/// A whole shade tree.
#[derive(Clone, Debug)]
pub struct Graph {
    pub name: String,
    pub kind: ShaderKind,
    pub params: Vec<Param>,
    pub nodes: Vec<Node>,
    /// The output node's name and where it was named.
    pub output: Option<(String, Loc)>,
    pub loc: Loc,
}

/// A node table as deserialised: `name`, `type` and any other key as an input.
pub struct RawNode {
    pub name: Option<Spanned<String>>,
    pub ty: Option<Spanned<String>>,
    pub inputs: Vec<(String, Spanned<toml::Value>)>,
}

impl<'de> Deserialize<'de> for RawNode {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawNode;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a node table (name, type and inputs)")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<RawNode, A::Error> {
                let mut n = RawNode {
                    name: None,
                    ty: None,
                    inputs: Vec::new(),
                };
                while let Some(k) = m.next_key::<String>()? {
                    match k.as_str() {
                        "name" => n.name = Some(m.next_value()?),
                        "type" => n.ty = Some(m.next_value()?),
                        _ => {
                            let v = m.next_value()?;
                            n.inputs.push((k, v));
                        }
                    }
                }
                Ok(n)
            }
        }
        d.deserialize_map(V)
    }
}

/// The nodes of a shader: the `[[node]]` array (each with a `name`) and the
/// `[nodes]` table (named by their keys, one inline table each), into [`Node`]s.
pub fn nodes_from_raw(
    file: &Arc<Path>,
    text: &str,
    raw: &[Spanned<RawNode>],
    table: &BTreeMap<String, Spanned<RawNode>>,
) -> Result<Vec<Node>, Error> {
    let mut all: Vec<(Spanned<String>, &Spanned<RawNode>)> = Vec::new();
    for r in raw {
        let at = Loc::new(file, text, r.span().start);
        let name = r
            .get_ref()
            .name
            .clone()
            .ok_or_else(|| at.err("node needs a `name`"))?;
        all.push((name, r));
    }
    for (k, r) in table {
        let at = Loc::new(file, text, r.span().start);
        if r.get_ref().name.is_some() {
            return Err(at.err(format!(
                "node \"{k}\": the key names a [nodes] entry; drop `name`"
            )));
        }
        all.push((Spanned::new(r.span(), k.clone()), r));
    }
    // File order, so that errors come in the order the nodes were written.
    all.sort_by_key(|(_, r)| r.span().start);
    let mut nodes: Vec<Node> = Vec::new();
    for (name, r) in all {
        let n = r.get_ref();
        let ty = n.ty.as_ref().ok_or_else(|| {
            Loc::new(file, text, r.span().start)
                .err(format!("node \"{}\" needs a `type`", name.get_ref()))
        })?;
        let loc = Loc::new(file, text, name.span().start);
        if name.get_ref().is_empty() || name.get_ref().contains(['.', ' ']) {
            return Err(loc.err(format!(
                "node name \"{}\" must be non-empty, without dots or spaces",
                name.get_ref()
            )));
        }
        if nodes.iter().any(|m| m.name == *name.get_ref()) {
            return Err(loc.err(format!("node \"{}\" defined twice", name.get_ref())));
        }
        let mut inputs = Vec::new();
        for (k, v) in &n.inputs {
            let iloc = Loc::new(file, text, v.span().start);
            let input = Input::from_toml(v.get_ref()).ok_or_else(|| {
                iloc.err(format!(
                    "input \"{k}\" of node \"{}\" must be a number, a string or a list",
                    name.get_ref()
                ))
            })?;
            inputs.push((k.clone(), input, iloc));
        }
        nodes.push(Node {
            name: name.get_ref().clone(),
            ty: ty.get_ref().clone(),
            inputs,
            loc,
        });
    }
    Ok(nodes)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGraphFile {
    kind: Spanned<String>,
    name: Option<String>,
    #[allow(dead_code)] // documentation in the file; not used by the compiler
    description: Option<String>,
    #[serde(default)]
    params: BTreeMap<String, Spanned<toml::Value>>,
    #[serde(default)]
    node: Vec<Spanned<RawNode>>,
    #[serde(default)]
    nodes: BTreeMap<String, Spanned<RawNode>>,
    output: Option<Spanned<String>>,
}

/// Parses a shader file (its text `text`, read from `file`).
pub fn parse_graph_file(file: &Path, text: &str) -> Result<Graph, Error> {
    let file: Arc<Path> = Arc::from(file);
    let raw: RawGraphFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(1, |s| line_of(text, s.start));
        let msg = e
            .message()
            .lines()
            .next()
            .unwrap_or("invalid TOML")
            .to_string();
        Error::input(&file, line, msg)
    })?;
    let kloc = Loc::new(&file, text, raw.kind.span().start);
    let kind = ShaderKind::from_name(raw.kind.get_ref()).ok_or_else(|| {
        kloc.err(format!(
            "unknown shader kind \"{}\" (expected surface, displacement, light or atmosphere)",
            raw.kind.get_ref()
        ))
    })?;
    let mut params = Vec::new();
    for (name, v) in &raw.params {
        params.push(param_from_toml(&file, text, name, v)?);
    }
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Graph {
        name: raw.name.unwrap_or(stem),
        kind,
        params,
        nodes: nodes_from_raw(&file, text, &raw.node, &raw.nodes)?,
        output: raw
            .output
            .as_ref()
            .map(|o| (o.get_ref().clone(), Loc::new(&file, text, o.span().start))),
        loc: kloc,
    })
}

/// A parameter declaration: `name = default` or `name = { type = "...", default = ... }`.
fn param_from_toml(
    file: &Arc<Path>,
    text: &str,
    name: &str,
    v: &Spanned<toml::Value>,
) -> Result<Param, Error> {
    let loc = Loc::new(file, text, v.span().start);
    let bad = || {
        loc.err(format!(
            "parameter \"{name}\": expected a default value or {{ type = \"...\", default = ... }}"
        ))
    };
    let (ty, default) = match v.get_ref() {
        toml::Value::Table(t) => {
            let ty = match t.get("type") {
                Some(toml::Value::String(s)) => {
                    Some(super::types::ShaderType::from_name(s).ok_or_else(|| {
                        loc.err(format!("parameter \"{name}\": unknown type \"{s}\""))
                    })?)
                }
                None => None,
                _ => return Err(bad()),
            };
            if t.keys().any(|k| k != "type" && k != "default") {
                return Err(bad());
            }
            let d = t.get("default").ok_or_else(bad)?;
            (ty, Input::from_toml(d).ok_or_else(bad)?)
        }
        other => (None, Input::from_toml(other).ok_or_else(bad)?),
    };
    Ok(Param {
        name: name.to_string(),
        ty,
        default,
        loc,
    })
}

/// Where a scene names a shader: a shader of the shipped library by name, or a file.
pub fn shader_path(scene_dir: &Path, name: &str) -> Option<PathBuf> {
    name.ends_with(".toml").then(|| scene_dir.join(name))
}
