//! Scene-file shaders: `[[material]]`, `[[displacement]]`, `[[light]]` and
//! `[atmosphere]` tables → compiled programs.
//!
//! A table names a shader (`shader = "plastic"`: the library, or a `.toml` file
//! beside the scene) and sets its parameters as keys, or holds an inline graph
//! (`[material.nodes]` / `[[material.node]]` plus `output`). The keys of the
//! earlier fixed shaders keep working: `ka`, `kd`, `ks`, `specular_color`,
//! `exponent` map onto the library's parameters, `color` and `opacity` are the
//! surface's Cs and Os, and a light's `type` names its library shader.

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer};
use toml::Spanned;

use crate::error::{Error, Result};
use crate::shading::compile::{self, Override};
use crate::shading::graph::{nodes_from_raw, Graph, RawNode};
use crate::shading::texture::TextureCache;
use crate::shading::{
    library, Input, Interpolation, Light, Loc, Material, NodeRegistry, Program, ShaderKind,
    SPECULAR_SCALE,
};

/// A shader table as written: its keys, and any inline nodes.
pub(super) struct ShaderTable {
    entries: Vec<(String, Spanned<toml::Value>)>,
    node: Vec<Spanned<RawNode>>,
    nodes: BTreeMap<String, Spanned<RawNode>>,
}

impl<'de> Deserialize<'de> for ShaderTable {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = ShaderTable;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a table")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<ShaderTable, A::Error> {
                let mut t = ShaderTable {
                    entries: Vec::new(),
                    node: Vec::new(),
                    nodes: BTreeMap::new(),
                };
                while let Some(k) = m.next_key::<String>()? {
                    match k.as_str() {
                        "node" => t.node = m.next_value()?,
                        "nodes" => t.nodes = m.next_value()?,
                        _ => {
                            let v = m.next_value()?;
                            t.entries.push((k, v));
                        }
                    }
                }
                Ok(t)
            }
        }
        d.deserialize_map(V)
    }
}

impl ShaderTable {
    fn take(&mut self, key: &str) -> Option<Spanned<toml::Value>> {
        let i = self.entries.iter().position(|(k, _)| k == key)?;
        Some(self.entries.remove(i).1)
    }

    fn inline(&self) -> bool {
        !self.node.is_empty() || !self.nodes.is_empty()
    }
}

/// What parsing shaders needs from the scene: the file (for errors and relative
/// paths) and the node types.
pub(super) struct Env<'a> {
    pub path: &'a Path,
    pub text: &'a str,
    pub registry: &'a NodeRegistry,
    /// The scene's textures: one instance per file and colour space.
    pub textures: Arc<TextureCache>,
}

/// Opens the textures `p` reads; a file that cannot be read is an error at its
/// node's line, or at `table` (the scene's line) for a node of a library shader.
pub(super) fn open_textures(p: &Program, table: &Loc) -> Result<()> {
    for (t, loc) in p.textures() {
        t.open().map_err(|m| {
            if library::is_library(&loc.file) {
                table.err(m)
            } else {
                loc.err(m)
            }
        })?;
    }
    Ok(())
}

impl Env<'_> {
    fn file(&self) -> Arc<Path> {
        Arc::from(self.path)
    }

    fn loc(&self, span: Range<usize>) -> Loc {
        Loc::new(&self.file(), self.text, span.start)
    }

    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> Error {
        self.loc(span).err(msg)
    }

    fn dir(&self) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    fn string(&self, v: &Spanned<toml::Value>, key: &str) -> Result<String> {
        match v.get_ref() {
            toml::Value::String(s) => Ok(s.clone()),
            _ => Err(self.err(v.span(), format!("{key} must be a string"))),
        }
    }

    fn number(&self, v: &Spanned<toml::Value>, key: &str) -> Result<f32> {
        let x = match v.get_ref() {
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Float(f) => *f,
            _ => return Err(self.err(v.span(), format!("{key} must be a number"))),
        };
        let y = x as f32;
        if !y.is_finite() {
            return Err(self.err(
                v.span(),
                format!("{key}: {x} is not a finite 32-bit number"),
            ));
        }
        Ok(y)
    }

    /// A colour: three numbers ≥ 0, or one (grey).
    fn color(&self, v: &Spanned<toml::Value>, key: &str) -> Result<Vec3> {
        let c = match v.get_ref() {
            toml::Value::Array(a) if a.len() == 3 => {
                let mut c = [0f32; 3];
                for (k, x) in a.iter().enumerate() {
                    c[k] = self.number(&Spanned::new(v.span(), x.clone()), key)?;
                }
                Vec3::from_array(c)
            }
            toml::Value::Integer(_) | toml::Value::Float(_) => Vec3::splat(self.number(v, key)?),
            _ => {
                return Err(self.err(
                    v.span(),
                    format!("{key} must be three numbers (or one, for grey)"),
                ))
            }
        };
        if c.min_element() < 0.0 {
            return Err(self.err(v.span(), format!("{key} components must be >= 0")));
        }
        Ok(c)
    }
}

/// Parameter value checks shared by every shader that has the parameter: the
/// ranges a user can get wrong, reported at the key's line.
pub(super) fn check_param(name: &str, v: &Input) -> std::result::Result<(), String> {
    let nums: Vec<f64> = match v {
        Input::Num(x) => vec![*x],
        Input::List(l) => l
            .iter()
            .filter_map(|x| match x {
                Input::Num(n) => Some(*n),
                _ => None,
            })
            .collect(),
        Input::Str(_) => return Ok(()),
    };
    type Rule = (&'static [&'static str], fn(f64) -> bool, &'static str);
    const RULES: &[Rule] = &[
        (
            &[
                "Ka",
                "Kd",
                "Ks",
                "Kr",
                "ka",
                "kd",
                "ks",
                "intensity",
                "c1",
                "c2",
                "c3",
                "beamdistribution",
                "conedeltaangle",
                "extinction",
                "weights",
                "exponent",
            ],
            |x| x >= 0.0,
            ">= 0",
        ),
        (
            &[
                "roughness",
                "ior",
                "checker_scale",
                "distance",
                "size",
                "shadow_width",
            ],
            |x| x > 0.0,
            "> 0",
        ),
        (
            &["shadow_bias", "shadow_slopebias", "shadow_blur"],
            |x| x >= 0.0,
            ">= 0",
        ),
        (
            &["shadow_resolution"],
            |x| (1.0..=16384.0).contains(&x) && x.fract() == 0.0,
            "a whole number of texels in 1..=16384",
        ),
        (
            &["shadow_samples"],
            |x| (1.0..=1024.0).contains(&x) && x.fract() == 0.0,
            "a whole number in 1..=1024",
        ),
        (
            &["cone_deg"],
            |x| x > 0.0 && x < 180.0,
            "in (0, 180) degrees",
        ),
        (
            &["coneangle"],
            |x| x > 0.0 && x < std::f64::consts::PI,
            "in (0, π) radians",
        ),
        (
            &[
                "Cs",
                "specularcolor",
                "lightcolor",
                "color",
                "color2",
                "background",
                "coppercolor",
            ],
            |x| x >= 0.0,
            "made of components >= 0",
        ),
    ];
    for (names, ok, what) in RULES {
        if names.contains(&name) && !nums.iter().all(|&x| ok(x)) {
            return Err(format!("{name} must be {what}, got {}", v.describe()));
        }
    }
    Ok(())
}

/// Maps a table key onto a shader parameter (name and value), given the graph.
type Rename = dyn Fn(&str, &Input, &Graph) -> Option<(String, Input)>;

/// Compiles the shader a table describes. `rename` maps the table's keys onto the
/// shader's parameter names (and converts values), given the graph.
fn program(
    env: &Env,
    table: &mut ShaderTable,
    span: Range<usize>,
    kind: ShaderKind,
    default_shader: &str,
    label: &str,
    rename: &Rename,
) -> Result<Program> {
    let file = env.file();
    let (graph, from_library) = if table.inline() {
        if let Some(s) = table.take("shader") {
            return Err(env.err(s.span(), "give either `shader` or inline nodes, not both"));
        }
        let output = table
            .take("output")
            .map(|o| Ok::<_, Error>((env.string(&o, "output")?, env.loc(o.span()))))
            .transpose()?;
        let g = Graph {
            name: label.to_string(),
            kind,
            params: Vec::new(),
            nodes: nodes_from_raw(&file, env.text, &table.node, &table.nodes)?,
            output,
            loc: env.loc(span.clone()),
        };
        (g, false)
    } else {
        let (name, at) = match table.take("shader") {
            Some(s) => (env.string(&s, "shader")?, s.span()),
            None => (default_shader.to_string(), span.clone()),
        };
        if let Some(o) = table.take("output") {
            return Err(env.err(o.span(), "`output` belongs to inline nodes"));
        }
        let g = library::load(&name, &env.dir()).map_err(|e| match e {
            Error::Usage(m) => env.err(at.clone(), m),
            other => other,
        })?;
        if g.kind != kind {
            return Err(env.err(
                at,
                format!(
                    "shader \"{name}\" is a {} shader, not a {kind} shader",
                    g.kind
                ),
            ));
        }
        let lib = library::graph(&name).is_some() && !name.ends_with(".toml");
        (g, lib)
    };
    let mut overrides = Vec::new();
    for (k, v) in std::mem::take(&mut table.entries) {
        let loc = env.loc(v.span());
        let input = Input::from_toml(v.get_ref()).ok_or_else(|| {
            loc.err(format!(
                "{k} must be a number, a string or a list of numbers"
            ))
        })?;
        let (name, value) = rename(&k, &input, &graph).unwrap_or((k.clone(), input));
        check_param(&name, &value).map_err(|m| loc.err(m))?;
        overrides.push(Override { name, value, loc });
    }
    let tex = compile::TexCtx {
        dir: env.dir(),
        cache: env.textures.clone(),
    };
    let mut p = compile::compile_with(&graph, &overrides, env.registry, Some(tex)).map_err(
        |e| match e {
            // A library shader's own lines mean nothing to the user: report at the table.
            Error::Input { file, msg, .. } if from_library && *file != *env.path => {
                env.err(span.clone(), format!("shader \"{}\": {msg}", graph.name))
            }
            other => other,
        },
    )?;
    p.name = label.to_string();
    Ok(p)
}

fn has_param(g: &Graph, name: &str) -> bool {
    g.params.iter().any(|p| p.name == name)
}

/// The old fixed-shader keys onto the library's parameter names: `ka` → `Ka` (when
/// the shader has no `ka` of its own), `specular_color` → `specularcolor`, and
/// `exponent` (a Blinn exponent) → `roughness` = SPECULAR_SCALE / exponent.
fn surface_key(k: &str, v: &Input, g: &Graph) -> Option<(String, Input)> {
    if has_param(g, k) {
        return None;
    }
    let to = match k {
        "ka" => "Ka",
        "kd" => "Kd",
        "ks" => "Ks",
        "specular_color" => "specularcolor",
        "exponent" if has_param(g, "roughness") => {
            let Input::Num(e) = v else { return None };
            if *e <= 0.0 {
                return Some(("exponent".into(), v.clone()));
            }
            return Some((
                "roughness".into(),
                Input::Num(f64::from(SPECULAR_SCALE) / e),
            ));
        }
        _ => return None,
    };
    Some((to.to_string(), v.clone()))
}

/// `[[displacement]]` entries: name → program.
pub(super) fn parse_displacements(
    env: &Env,
    raw: &mut [Spanned<ShaderTable>],
) -> Result<Vec<(String, Arc<Program>)>> {
    let mut out: Vec<(String, Arc<Program>)> = Vec::new();
    for t in raw.iter_mut() {
        let span = t.span();
        let table = t.get_mut();
        let name = table
            .take("name")
            .ok_or_else(|| env.err(span.clone(), "displacement needs a `name`"))?;
        let n = env.string(&name, "name")?;
        if out.iter().any(|(m, _)| *m == n) {
            return Err(env.err(name.span(), format!("displacement \"{n}\" defined twice")));
        }
        let p = program(
            env,
            table,
            span,
            ShaderKind::Displacement,
            "",
            &format!("{n} (displacement)"),
            &|_, _, _| None,
        )?;
        out.push((n, Arc::new(p)));
    }
    Ok(out)
}

/// `[[material]]` entries.
pub(super) fn parse_materials(
    env: &Env,
    raw: &mut [Spanned<ShaderTable>],
    displacements: &[(String, Arc<Program>)],
) -> Result<(Vec<Material>, Vec<Loc>)> {
    let mut out: Vec<Material> = Vec::new();
    let mut locs = Vec::new();
    for t in raw.iter_mut() {
        let span = t.span();
        locs.push(env.loc(span.clone()));
        let table = t.get_mut();
        let name_v = table
            .take("name")
            .ok_or_else(|| env.err(span.clone(), "material needs a `name`"))?;
        let name = env.string(&name_v, "name")?;
        if out.iter().any(|m| m.name == name) {
            return Err(env.err(name_v.span(), format!("material \"{name}\" defined twice")));
        }
        let interpolation = match table.take("shading") {
            None => Interpolation::Phong,
            Some(s) => match env.string(&s, "shading")?.as_str() {
                "phong" => Interpolation::Phong,
                "gouraud" => Interpolation::Gouraud,
                other => {
                    return Err(env.err(
                        s.span(),
                        format!("unknown shading \"{other}\" (expected phong or gouraud)"),
                    ))
                }
            },
        };
        let color = match table.take("color").or_else(|| table.take("Cs")) {
            None => Vec3::ONE,
            Some(c) => env.color(&c, "color")?,
        };
        let opacity = match table.take("opacity").or_else(|| table.take("Os")) {
            None => Vec3::ONE,
            Some(o) => {
                let v = env.color(&o, "opacity")?;
                if v.max_element() > 1.0 {
                    return Err(env.err(
                        o.span(),
                        format!("opacity must be in [0, 1], got {}", v.max_element()),
                    ));
                }
                v
            }
        };
        let displacement = match table.take("displacement") {
            None => None,
            Some(d) => {
                let dn = env.string(&d, "displacement")?;
                Some(
                    displacements
                        .iter()
                        .find(|(n, _)| *n == dn)
                        .map(|(_, p)| p.clone())
                        .ok_or_else(|| {
                            env.err(
                                d.span(),
                                format!("unknown displacement \"{dn}\" (define it in a [[displacement]] table)"),
                            )
                        })?,
                )
            }
        };
        let displacement_bound = match table.take("displacement_bound") {
            None => 0.0,
            Some(b) => {
                let v = env.number(&b, "displacement_bound")?;
                if v < 0.0 {
                    return Err(env.err(b.span(), "displacement_bound must be >= 0"));
                }
                v
            }
        };
        if let (Some(_), Some(r)) = (
            table.entries.iter().find(|(k, _)| k == "exponent"),
            table.entries.iter().find(|(k, _)| k == "roughness"),
        ) {
            return Err(env.err(r.1.span(), "give either roughness or exponent, not both"));
        }
        let shader = if table.inline() {
            "inline".to_string()
        } else {
            table
                .entries
                .iter()
                .find(|(k, _)| k == "shader")
                .and_then(|(_, v)| v.get_ref().as_str().map(str::to_string))
                .unwrap_or_else(|| "plastic".into())
        };
        let surface = program(
            env,
            table,
            span,
            ShaderKind::Surface,
            "plastic",
            &format!("{name} ({shader})"),
            &surface_key,
        )?;
        out.push(Material {
            name,
            surface: Arc::new(surface),
            displacement,
            displacement_bound,
            color,
            opacity,
            interpolation,
        });
    }
    Ok((out, locs))
}

/// `[[light]]` entries. `type` names a library light shader (the scene format's
/// ambient, distant, point and spot lights), as `shader` does.
pub(super) fn parse_lights(env: &Env, raw: &mut [Spanned<ShaderTable>]) -> Result<Vec<Light>> {
    let mut out = Vec::new();
    for (i, t) in raw.iter_mut().enumerate() {
        let span = t.span();
        let table = t.get_mut();
        let name = match table.take("name") {
            Some(n) => env.string(&n, "name")?,
            None => format!("light{i}"),
        };
        if let Some(ty) = table.take("type") {
            let s = env.string(&ty, "type")?;
            if !matches!(s.as_str(), "ambient" | "distant" | "point" | "spot") {
                return Err(env.err(
                    ty.span(),
                    format!("unknown light type \"{s}\" (expected one of ambient, distant, point, spot; or `shader`)"),
                ));
            }
            if let Some(sh) = table.take("shader") {
                return Err(env.err(sh.span(), "give either `type` or `shader`, not both"));
            }
            table.entries.push((
                "shader".into(),
                Spanned::new(ty.span(), toml::Value::String(s)),
            ));
        } else if table.entries.iter().all(|(k, _)| k != "shader") && !table.inline() {
            return Err(env.err(span, "light needs a `type` or a `shader`"));
        }
        let shader = table
            .entries
            .iter()
            .find(|(k, _)| k == "shader")
            .and_then(|(_, v)| v.get_ref().as_str().map(str::to_string))
            .unwrap_or_else(|| "inline".into());
        shadow_keys(env, table, &shader)?;
        let p = program(
            env,
            table,
            span.clone(),
            ShaderKind::Light,
            "",
            &format!("{name} ({shader})"),
            &|_, _, _| None,
        )?;
        open_textures(&p, &env.loc(span))?;
        out.push(Light {
            name,
            program: Arc::new(p),
        });
    }
    Ok(out)
}

/// The keys of a light's shadows (`shadows`, `shadow_resolution`, `shadow_bias`,
/// `shadow_samples`, `shadow_blur`, `shadow_width`) onto the parameters of a light
/// shader with a shadow lookup (`shadowname`, …: the library's distant, point and
/// spot lights): `shadows = true | "auto"` is a depth map, `"raytraced"` a ray,
/// `false` none; `shadow_bias = [constant, slope]` sets both biases.
fn shadow_keys(env: &Env, table: &mut ShaderTable, shader: &str) -> Result<()> {
    const KEYS: &[&str] = &[
        "shadows",
        "shadow_resolution",
        "shadow_bias",
        "shadow_samples",
        "shadow_blur",
        "shadow_width",
    ];
    let Some((key, at)) = table
        .entries
        .iter()
        .find(|(k, _)| KEYS.contains(&k.as_str()))
        .map(|(k, v)| (k.clone(), v.span()))
    else {
        return Ok(());
    };
    let casts = !table.inline()
        && library::load(shader, &env.dir()).is_ok_and(|g| has_param(&g, "shadowname"));
    if !casts {
        return Err(env.err(
            at,
            format!(
                "{key}: a light of shader \"{shader}\" cannot cast shadows (shadow keys need a light shader with a `shadowname` parameter: the library's distant, point, spot, distantlight, pointlight and spotlight)"
            ),
        ));
    }
    if let Some(v) = table.take("shadows") {
        let name = match v.get_ref() {
            toml::Value::Boolean(true) => "auto",
            toml::Value::Boolean(false) => "",
            toml::Value::String(s) if s == "auto" => "auto",
            toml::Value::String(s) if s == "raytraced" || s == "raytrace" => "raytrace",
            _ => {
                return Err(env.err(
                    v.span(),
                    "shadows must be true (a shadow map), false, \"auto\" or \"raytraced\"",
                ))
            }
        };
        table.entries.push((
            "shadowname".into(),
            Spanned::new(v.span(), toml::Value::String(name.into())),
        ));
    }
    let bias = table.entries.iter().position(|(k, _)| k == "shadow_bias");
    if let Some(i) = bias {
        let v = table.entries[i].1.clone();
        if let toml::Value::Array(a) = v.get_ref() {
            if a.len() != 2 {
                return Err(env.err(
                    v.span(),
                    "shadow_bias must be a number (constant) or [constant, slope]",
                ));
            }
            table.entries[i].1 = Spanned::new(v.span(), a[0].clone());
            table.entries.push((
                "shadow_slopebias".into(),
                Spanned::new(v.span(), a[1].clone()),
            ));
        }
    }
    Ok(())
}

/// The `[atmosphere]` table.
pub(super) fn parse_atmosphere(
    env: &Env,
    raw: Option<&mut Spanned<ShaderTable>>,
) -> Result<Option<Arc<Program>>> {
    let Some(t) = raw else { return Ok(None) };
    let span = t.span();
    let table = t.get_mut();
    if !table.inline() && table.entries.iter().all(|(k, _)| k != "shader") {
        return Err(env.err(span, "atmosphere needs a `shader` or inline nodes"));
    }
    let shader = table
        .entries
        .iter()
        .find(|(k, _)| k == "shader")
        .and_then(|(_, v)| v.get_ref().as_str().map(str::to_string))
        .unwrap_or_else(|| "inline".into());
    let p = program(
        env,
        table,
        span.clone(),
        ShaderKind::Atmosphere,
        "",
        &format!("atmosphere ({shader})"),
        &|_, _, _| None,
    )?;
    open_textures(&p, &env.loc(span))?;
    Ok(Some(Arc::new(p)))
}
