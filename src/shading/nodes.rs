//! The built-in node types: their inputs, types and defaults, and how each lowers
//! to instructions. `docs/shading.md` lists them with their formulas and sources.
//!
//! Most nodes are one instruction; a few expand into several (distance, checker,
//! attenuation, the derivative nodes). Output nodes (`surface`, `displacement`,
//! `atmosphere`, and the light forms `illuminate`, `solar`, `ambientlight`) lower to
//! nothing: the compiler reads their inputs as the shader's results.

use glam::Vec3;

use super::compile::{Axis, Bound, Builder};
use super::program::{Op, Operand, Space, XformKind};
use super::shadow::{ShadowKind, ShadowOp, ShadowSpec, MAX_RESOLUTION};
use super::texture::{ColorSpace, EnvOp, Filter, TexOp, Wrap, DEFAULT_FILTER};
use super::types::{ShaderKind, ShaderType, Value};

/// The type an input accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortTy {
    /// Exactly this type (with the usual conversions).
    Is(ShaderType),
    /// The node's generic type: float or any one triple type, shared by all `T`
    /// inputs (and the output, for `OutTy::T`).
    T,
    /// Any triple.
    Triple,
    /// point, vector or normal.
    Geom,
    /// One float or a list of floats.
    ListF,
    /// A list of `T` values.
    ListT,
}

/// What an unconnected input is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Dflt {
    Required,
    /// May be left out (the node's lowering knows).
    Optional,
    F(f32),
    V(Vec3),
    /// A global (by its scene-file name).
    G(&'static str),
    S(&'static str),
}

#[derive(Clone, Copy, Debug)]
pub struct Port {
    pub name: &'static str,
    pub ty: PortTy,
    pub dflt: Dflt,
}

/// The output type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutTy {
    Is(ShaderType),
    T,
    /// The type of input `k` (normalize keeps a normal a normal).
    SameAs(usize),
    /// An output node.
    None,
}

/// Where a node may appear.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    Any,
    /// Reads the scene's lights: surface and atmosphere shaders.
    Lit,
    /// The output node of this kind of shader.
    Output(ShaderKind),
    /// Light shaders only (reads where the light is: `shadow`).
    Light,
}

pub type Lower = fn(&mut Builder, &[Bound], ShaderType) -> Result<Option<Operand>, String>;

pub struct Builtin {
    pub name: &'static str,
    pub ports: &'static [Port],
    pub out: OutTy,
    pub scope: Scope,
    pub lower: Lower,
}

const fn p(name: &'static str, ty: PortTy, dflt: Dflt) -> Port {
    Port { name, ty, dflt }
}

use Dflt::{Optional, Required, F, G, S};
use PortTy::{Geom, Is, ListF, ListT, Triple, T};
use ShaderType::{Color, Float, Normal, Point, String as Str, Vector};

const A: Port = p("a", T, Required);
const B: Port = p("b", T, Required);
const UNARY: &[Port] = &[A];
const BINARY: &[Port] = &[A, B];
const GEOM2: &[Port] = &[p("a", Geom, Required), p("b", Geom, Required)];
const XYZ: &[Port] = &[
    p("x", Is(Float), F(0.0)),
    p("y", Is(Float), F(0.0)),
    p("z", Is(Float), F(0.0)),
];
const NV: [Port; 2] = [p("N", Is(Normal), Required), p("V", Is(Vector), Required)];
const FLAPS: [Port; 2] = [
    p("flaps_min", Is(Point), Optional),
    p("flaps_max", Is(Point), Optional),
];

macro_rules! simple {
    ($name:expr, $ports:expr, $out:expr, $op:expr) => {
        Builtin {
            name: $name,
            ports: $ports,
            out: $out,
            scope: Scope::Any,
            lower: |b, a, _| Ok(Some(b.op($op, &ops(a)))),
        }
    };
}

/// The operands of single-valued bound inputs, in port order (absent ones skipped).
fn ops(a: &[Bound]) -> Vec<Operand> {
    a.iter()
        .filter_map(|x| match x {
            Bound::One(o, _) => Some(*o),
            _ => None,
        })
        .collect()
}

fn one(a: &Bound) -> Operand {
    match a {
        Bound::One(o, _) => *o,
        _ => unreachable!("a single-valued input"),
    }
}

fn output_node(_: &mut Builder, _: &[Bound], _: ShaderType) -> Result<Option<Operand>, String> {
    Ok(None)
}

/// The constant value of an input that must be constant.
fn constant<'a>(b: &'a Builder, a: &Bound, what: &str) -> Result<&'a Value, String> {
    match a {
        Bound::One(o, _) => b
            .constant(*o)
            .ok_or_else(|| format!("input \"{what}\" must be a constant")),
        _ => Err(format!("input \"{what}\" must be a constant")),
    }
}

fn string<'a>(a: &'a Bound, what: &str) -> Result<&'a str, String> {
    match a {
        Bound::Str(s) => Ok(s),
        _ => Err(format!("input \"{what}\" must be a string")),
    }
}

fn space(s: &str) -> Result<Space, String> {
    Space::from_name(s).ok_or_else(|| {
        format!("unknown space \"{s}\" (expected world, current, camera, object or shader)")
    })
}

fn xform_point(b: &mut Builder, a: &[Bound], _: ShaderType) -> Result<Option<Operand>, String> {
    lower_xform(b, a, XformKind::Point)
}

fn xform_vector(b: &mut Builder, a: &[Bound], _: ShaderType) -> Result<Option<Operand>, String> {
    lower_xform(b, a, XformKind::Vector)
}

fn xform_normal(b: &mut Builder, a: &[Bound], _: ShaderType) -> Result<Option<Operand>, String> {
    lower_xform(b, a, XformKind::Normal)
}

fn lower_xform(b: &mut Builder, a: &[Bound], kind: XformKind) -> Result<Option<Operand>, String> {
    let (from, to) = (space(string(&a[1], "from")?)?, space(string(&a[2], "to")?)?);
    if from == to {
        return Ok(Some(one(&a[0])));
    }
    Ok(Some(b.op(Op::Transform { kind, from, to }, &[one(&a[0])])))
}

/// The elements of a list input (a single value is a list of one).
fn list(a: &Bound) -> Vec<Operand> {
    match a {
        Bound::One(o, _) => vec![*o],
        Bound::List(v) => v.iter().map(|(o, _)| *o).collect(),
        _ => Vec::new(),
    }
}

fn choice<T>(
    a: &Bound,
    what: &str,
    names: &[&str],
    parse: fn(&str) -> Option<T>,
) -> Result<T, String> {
    let s = string(a, what)?;
    parse(s).ok_or_else(|| {
        format!(
            "unknown {what} \"{s}\" (expected one of {})",
            names.join(", ")
        )
    })
}

fn filter_of(a: &Bound) -> Result<Filter, String> {
    match string(a, "filter")? {
        "" => Ok(DEFAULT_FILTER),
        _ => choice(a, "filter", Filter::NAMES, Filter::from_name),
    }
}

/// `texture` / `ftexture`: an image lookup over the footprint of (s, t).
fn lower_texture(b: &mut Builder, a: &[Bound], float: bool) -> Result<Option<Operand>, String> {
    let name = string(&a[0], "file")?;
    if name.is_empty() {
        // No texture: the identity of a product (RenderMan's shaders test
        // `texturename != ""` before multiplying).
        return Ok(Some(if float {
            b.f(1.0)
        } else {
            b.konst(Value::Triple(Color, Vec3::ONE))
        }));
    }
    let filter = filter_of(&a[3])?;
    let swrap = choice(&a[6], "swrap", Wrap::NAMES, Wrap::from_name)?;
    let twrap = choice(&a[7], "twrap", Wrap::NAMES, Wrap::from_name)?;
    let cs = match string(&a[8], "colorspace")? {
        "auto" if float => ColorSpace::Linear,
        "auto" | "srgb" => ColorSpace::Srgb,
        "linear" => ColorSpace::Linear,
        other => {
            return Err(format!(
                "unknown colorspace \"{other}\" (expected auto, srgb or linear)"
            ))
        }
    };
    let channel = if float {
        let c = constant(b, &a[9], "channel")?.as_float().unwrap_or(-1.0);
        if !(c == 0.0 || c == 1.0 || c == 2.0 || c == 3.0) {
            return Err(format!(
                "texture channel must be 0, 1, 2 or 3 (alpha), got {c}"
            ));
        }
        Some(c as u8)
    } else {
        None
    };
    let texture = b.texture(name, cs);
    let (s, t) = (one(&a[1]), one(&a[2]));
    let d = if filter.needs_footprint() {
        [
            b.deriv(s, Axis::X),
            b.deriv(t, Axis::X),
            b.deriv(s, Axis::Y),
            b.deriv(t, Axis::Y),
        ]
    } else {
        [b.f(0.0); 4]
    };
    let op = TexOp {
        texture,
        filter,
        swrap,
        twrap,
        channel,
        loc: b.loc.clone().expect("set by the compiler"),
    };
    Ok(Some(b.op(
        Op::Texture(std::sync::Arc::new(op)),
        &[s, t, d[0], d[1], d[2], d[3], one(&a[4]), one(&a[5])],
    )))
}

const TEXTURE_PORTS: [Port; 10] = [
    p("file", Is(Str), Required),
    p("s", Is(Float), G("s")),
    p("t", Is(Float), G("t")),
    p("filter", Is(Str), S("")),
    p("blur", Is(Float), F(0.0)),
    p("width", Is(Float), F(1.0)),
    p("swrap", Is(Str), S("periodic")),
    p("twrap", Is(Str), S("periodic")),
    p("colorspace", Is(Str), S("auto")),
    p("channel", Is(Float), F(0.0)),
];

/// `shadow`: RenderMan's `shadow(name, P)` in a light shader.
fn lower_shadow(b: &mut Builder, a: &[Bound]) -> Result<Option<Operand>, String> {
    let kind = match string(&a[0], "map")? {
        // No shadow: nothing occludes (the light's Cl·(1 − 0) then folds away).
        "" => return Ok(Some(b.f(0.0))),
        "auto" => ShadowKind::Map,
        "raytrace" | "raytraced" => ShadowKind::Raytrace,
        other => {
            return Err(format!(
                "unknown shadow map \"{other}\" (expected \"\" for none, \"auto\" for the map the renderer makes, or \"raytrace\")"
            ))
        }
    };
    let num = |b: &Builder, k: usize, what: &str| -> Result<f32, String> {
        constant(b, &a[k], what)?
            .as_float()
            .ok_or_else(|| format!("input \"{what}\" must be a number"))
    };
    let resolution = num(b, 3, "resolution")?;
    if !(resolution >= 1.0 && resolution <= MAX_RESOLUTION as f32) || resolution.fract() != 0.0 {
        return Err(format!(
            "shadow resolution must be a whole number of texels in 1..={MAX_RESOLUTION}, got {resolution}"
        ));
    }
    let samples = num(b, 2, "samples")?;
    if !(1.0..=1024.0).contains(&samples) || samples.fract() != 0.0 {
        return Err(format!(
            "shadow samples must be a whole number in 1..=1024, got {samples}"
        ));
    }
    let (bias, slope_bias) = (num(b, 4, "bias")?, num(b, 5, "slopebias")?);
    let (blur, width) = (num(b, 6, "blur")?, num(b, 7, "width")?);
    for (v, what) in [(bias, "bias"), (slope_bias, "slopebias"), (blur, "blur")] {
        if v.is_nan() || v < 0.0 {
            return Err(format!("shadow {what} must be >= 0, got {v}"));
        }
    }
    if width.is_nan() || width <= 0.0 {
        return Err(format!("shadow width must be > 0, got {width}"));
    }
    let p = one(&a[1]);
    let (dx, dy) = if kind == ShadowKind::Map {
        (b.deriv(p, Axis::X), b.deriv(p, Axis::Y))
    } else {
        let z = b.konst(Value::Triple(Vector, Vec3::ZERO));
        (z, z)
    };
    let op = ShadowOp {
        spec: ShadowSpec {
            kind,
            resolution: resolution as u32,
            samples: samples as u32,
            bias,
            slope_bias,
            blur,
            width,
        },
        emission: std::sync::OnceLock::new(),
    };
    Ok(Some(
        b.op(Op::Shadow(std::sync::Arc::new(op)), &[p, dx, dy]),
    ))
}

/// The built-in node types.
pub static BUILTINS: &[Builtin] = &[
    // --- shadows (Williams 1978, Reeves et al. 1987; RenderMan shadow())
    Builtin {
        name: "shadow",
        ports: &[
            p("map", Is(Str), Required),
            p("P", Is(Point), G("Ps")),
            p("samples", Is(Float), F(16.0)),
            p("resolution", Is(Float), F(1024.0)),
            p("bias", Is(Float), F(0.01)),
            p("slopebias", Is(Float), F(1.5)),
            p("blur", Is(Float), F(0.0)),
            p("width", Is(Float), F(1.0)),
        ],
        out: OutTy::Is(Float),
        scope: Scope::Light,
        lower: |b, a, _| lower_shadow(b, a),
    },
    // --- textures (Foley §16.3.2, §17.4; RenderMan texture(), environment())
    Builtin {
        name: "texture",
        ports: {
            const P: [Port; 9] = [
                TEXTURE_PORTS[0],
                TEXTURE_PORTS[1],
                TEXTURE_PORTS[2],
                TEXTURE_PORTS[3],
                TEXTURE_PORTS[4],
                TEXTURE_PORTS[5],
                TEXTURE_PORTS[6],
                TEXTURE_PORTS[7],
                TEXTURE_PORTS[8],
            ];
            &P
        },
        out: OutTy::Is(Color),
        scope: Scope::Any,
        lower: |b, a, _| lower_texture(b, a, false),
    },
    Builtin {
        name: "ftexture",
        ports: &TEXTURE_PORTS,
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| lower_texture(b, a, true),
    },
    Builtin {
        name: "environment",
        ports: &[
            p("file", Is(Str), Required),
            p("R", Is(Vector), Required),
            p("filter", Is(Str), S("")),
            p("blur", Is(Float), F(0.0)),
            p("width", Is(Float), F(1.0)),
        ],
        out: OutTy::Is(Color),
        scope: Scope::Any,
        lower: |b, a, _| {
            let name = string(&a[0], "file")?;
            if name.is_empty() {
                return Ok(Some(b.konst(Value::Triple(Color, Vec3::ZERO))));
            }
            let filter = filter_of(&a[2])?;
            let texture = b.texture(name, ColorSpace::Srgb);
            let r = one(&a[1]);
            let (dx, dy) = if filter.needs_footprint() {
                (b.deriv(r, Axis::X), b.deriv(r, Axis::Y))
            } else {
                let z = b.konst(Value::Triple(Vector, Vec3::ZERO));
                (z, z)
            };
            let op = EnvOp {
                texture,
                filter,
                loc: b.loc.clone().expect("set by the compiler"),
            };
            Ok(Some(b.op(
                Op::Environment(std::sync::Arc::new(op)),
                &[r, dx, dy, one(&a[3]), one(&a[4])],
            )))
        },
    },
    // --- arithmetic (float or any triple, element-wise)
    simple!("add", BINARY, OutTy::T, Op::Add),
    simple!("sub", BINARY, OutTy::T, Op::Sub),
    simple!("mul", BINARY, OutTy::T, Op::Mul),
    simple!("div", BINARY, OutTy::T, Op::Div),
    simple!("min", BINARY, OutTy::T, Op::Min),
    simple!("max", BINARY, OutTy::T, Op::Max),
    simple!("mod", BINARY, OutTy::T, Op::Mod),
    simple!("pow", BINARY, OutTy::T, Op::Pow),
    simple!("neg", UNARY, OutTy::T, Op::Neg),
    simple!("abs", UNARY, OutTy::T, Op::Abs),
    simple!("sqrt", UNARY, OutTy::T, Op::Sqrt),
    simple!("floor", UNARY, OutTy::T, Op::Floor),
    simple!("ceil", UNARY, OutTy::T, Op::Ceil),
    simple!("sin", UNARY, OutTy::T, Op::Sin),
    simple!("cos", UNARY, OutTy::T, Op::Cos),
    simple!("exp", UNARY, OutTy::T, Op::Exp),
    simple!("log", UNARY, OutTy::T, Op::Log),
    simple!("sign", UNARY, OutTy::T, Op::Sign),
    simple!("mix", &[A, B, p("t", T, Required)], OutTy::T, Op::Mix),
    simple!(
        "clamp",
        &[p("x", T, Required), p("lo", T, F(0.0)), p("hi", T, F(1.0))],
        OutTy::T,
        Op::Clamp
    ),
    simple!(
        "step",
        &[p("edge", T, Required), p("x", T, Required)],
        OutTy::T,
        Op::Step
    ),
    simple!(
        "smoothstep",
        &[
            p("e0", T, Required),
            p("e1", T, Required),
            p("x", T, Required)
        ],
        OutTy::T,
        Op::Smoothstep
    ),
    simple!(
        "select",
        &[p("cond", Is(Float), Required), A, B],
        OutTy::T,
        Op::Select
    ),
    simple!(
        "less",
        &[p("a", Is(Float), Required), p("b", Is(Float), Required)],
        OutTy::Is(Float),
        Op::Less
    ),
    Builtin {
        name: "spline",
        ports: &[p("t", Is(Float), Required), p("values", ListT, Required)],
        out: OutTy::T,
        scope: Scope::Any,
        lower: |b, a, _| {
            let knots = list(&a[1]);
            if knots.len() < 4 || knots.len() > super::eval::MAX_ARGS - 1 {
                return Err(format!(
                    "spline needs 4 to {} values, got {}",
                    super::eval::MAX_ARGS - 1,
                    knots.len()
                ));
            }
            let mut args = vec![one(&a[0])];
            args.extend(knots);
            Ok(Some(b.op(Op::Spline, &args)))
        },
    },
    // --- vectors
    simple!("dot", GEOM2, OutTy::Is(Float), Op::Dot),
    simple!("cross", GEOM2, OutTy::Is(Vector), Op::Cross),
    simple!(
        "length",
        &[p("v", Geom, Required)],
        OutTy::Is(Float),
        Op::Length
    ),
    Builtin {
        name: "distance",
        ports: GEOM2,
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let d = b.op(Op::Sub, &[one(&a[0]), one(&a[1])]);
            Ok(Some(b.op(Op::Length, &[d])))
        },
    },
    simple!(
        "normalize",
        &[p("v", Geom, Required)],
        OutTy::SameAs(0),
        Op::Normalize
    ),
    simple!(
        "faceforward",
        &[
            p("N", Geom, Required),
            p("I", Geom, G("I")),
            p("Nref", Geom, G("Ng"))
        ],
        OutTy::SameAs(0),
        Op::FaceForward
    ),
    simple!(
        "reflect",
        &[p("I", Geom, Required), p("N", Geom, Required)],
        OutTy::Is(Vector),
        Op::Reflect
    ),
    simple!(
        "refract",
        &[
            p("I", Geom, Required),
            p("N", Geom, Required),
            p("eta", Is(Float), Required)
        ],
        OutTy::Is(Vector),
        Op::Refract
    ),
    Builtin {
        name: "comp",
        ports: &[p("v", Triple, Required), p("index", Is(Float), Required)],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let i = constant(b, &a[1], "index")?.as_float().unwrap_or(-1.0);
            if !(i == 0.0 || i == 1.0 || i == 2.0) {
                return Err(format!("comp index must be 0, 1 or 2, got {i}"));
            }
            Ok(Some(b.op(Op::Comp(i as u8), &[one(&a[0])])))
        },
    },
    simple!("color", XYZ, OutTy::Is(Color), Op::Make3),
    simple!("point", XYZ, OutTy::Is(Point), Op::Make3),
    simple!("vector", XYZ, OutTy::Is(Vector), Op::Make3),
    simple!("normal", XYZ, OutTy::Is(Normal), Op::Make3),
    Builtin {
        name: "transform",
        ports: &[
            p("P", Is(Point), Required),
            p("from", Is(Str), S("world")),
            p("to", Is(Str), S("world")),
        ],
        out: OutTy::Is(Point),
        scope: Scope::Any,
        lower: xform_point,
    },
    Builtin {
        name: "vtransform",
        ports: &[
            p("V", Is(Vector), Required),
            p("from", Is(Str), S("world")),
            p("to", Is(Str), S("world")),
        ],
        out: OutTy::Is(Vector),
        scope: Scope::Any,
        lower: xform_vector,
    },
    Builtin {
        name: "ntransform",
        ports: &[
            p("N", Is(Normal), Required),
            p("from", Is(Str), S("world")),
            p("to", Is(Str), S("world")),
        ],
        out: OutTy::Is(Normal),
        scope: Scope::Any,
        lower: xform_normal,
    },
    // --- procedural textures (Foley §16.3.4)
    simple!(
        "noise",
        &[p("P", Is(Point), G("P"))],
        OutTy::Is(Float),
        Op::Noise(1)
    ),
    simple!(
        "cnoise",
        &[p("P", Is(Point), G("P"))],
        OutTy::Is(Color),
        Op::Noise(3)
    ),
    simple!(
        "vnoise",
        &[p("P", Is(Point), G("P"))],
        OutTy::Is(Vector),
        Op::Noise(3)
    ),
    Builtin {
        name: "turbulence",
        ports: &[p("P", Is(Point), G("P")), p("octaves", Is(Float), F(6.0))],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let o = constant(b, &a[1], "octaves")?.as_float().unwrap_or(0.0);
            if !(1.0..=16.0).contains(&o) || o.fract() != 0.0 {
                return Err(format!(
                    "turbulence octaves must be an integer in 1..=16, got {o}"
                ));
            }
            Ok(Some(b.op(Op::Turbulence(o as u8), &[one(&a[0])])))
        },
    },
    Builtin {
        // 0 where ⌊s·f⌋ + ⌊t·f⌋ is even, 1 where odd.
        name: "checker",
        ports: &[
            p("s", Is(Float), G("s")),
            p("t", Is(Float), G("t")),
            p("frequency", Is(Float), F(8.0)),
        ],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let f = one(&a[2]);
            let si = b.op(Op::Mul, &[one(&a[0]), f]);
            let ti = b.op(Op::Mul, &[one(&a[1]), f]);
            let (fs, ft) = (b.op(Op::Floor, &[si]), b.op(Op::Floor, &[ti]));
            let sum = b.op(Op::Add, &[fs, ft]);
            let two = b.f(2.0);
            Ok(Some(b.op(Op::Mod, &[sum, two])))
        },
    },
    // --- illumination (Foley §16.1–16.2, §16.7)
    Builtin {
        name: "ambient",
        ports: &[],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, _, _| Ok(Some(b.op(Op::Ambient, &[]))),
    },
    Builtin {
        name: "diffuse",
        ports: &[p("N", Is(Normal), Required)],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, a, _| Ok(Some(b.op(Op::Diffuse, &ops(a)))),
    },
    Builtin {
        name: "specular",
        ports: &[
            NV[0],
            NV[1],
            p("roughness", Is(Float), F(0.1)),
            p("roughness_scale", Is(Float), F(super::SPECULAR_SCALE)),
        ],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, a, _| Ok(Some(b.op(Op::Specular, &ops(a)))),
    },
    Builtin {
        name: "phong",
        ports: &[NV[0], NV[1], p("size", Is(Float), F(20.0))],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, a, _| Ok(Some(b.op(Op::Phong, &ops(a)))),
    },
    Builtin {
        name: "blinn",
        ports: &[NV[0], NV[1], p("exponent", Is(Float), F(20.0))],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, a, _| Ok(Some(b.op(Op::Blinn, &ops(a)))),
    },
    Builtin {
        name: "cooktorrance",
        ports: &[
            NV[0],
            NV[1],
            p("roughness", ListF, F(0.1)),
            p("weights", ListF, Optional),
            p("ior", Is(Float), F(1.5)),
            p("extinction", Is(Float), F(0.0)),
        ],
        out: OutTy::Is(Color),
        scope: Scope::Lit,
        lower: |b, a, _| {
            let ms = list(&a[2]);
            let ws = list(&a[3]);
            if ms.is_empty() || ms.len() > 8 {
                return Err(format!(
                    "cooktorrance takes 1 to 8 roughness values, got {}",
                    ms.len()
                ));
            }
            let ws = if ws.is_empty() {
                let w = b.f(1.0 / ms.len() as f32);
                vec![w; ms.len()]
            } else if ws.len() == ms.len() {
                ws
            } else {
                return Err(format!(
                    "cooktorrance has {} roughness values but {} weights",
                    ms.len(),
                    ws.len()
                ));
            };
            let mut args = vec![one(&a[0]), one(&a[1]), one(&a[4]), one(&a[5])];
            for (m, w) in ms.iter().zip(&ws) {
                args.push(*m);
                args.push(*w);
            }
            Ok(Some(b.op(
                Op::CookTorrance {
                    lobes: ms.len() as u8,
                },
                &args,
            )))
        },
    },
    // --- derivatives
    Builtin {
        name: "Dx",
        ports: &[p("x", T, Required)],
        out: OutTy::T,
        scope: Scope::Any,
        lower: |b, a, _| Ok(Some(b.deriv(one(&a[0]), Axis::X))),
    },
    Builtin {
        name: "Dy",
        ports: &[p("x", T, Required)],
        out: OutTy::T,
        scope: Scope::Any,
        lower: |b, a, _| Ok(Some(b.deriv(one(&a[0]), Axis::Y))),
    },
    Builtin {
        name: "Du",
        ports: &[p("x", T, Required)],
        out: OutTy::T,
        scope: Scope::Any,
        lower: |b, a, _| Ok(Some(b.param_deriv(one(&a[0]), false))),
    },
    Builtin {
        name: "Dv",
        ports: &[p("x", T, Required)],
        out: OutTy::T,
        scope: Scope::Any,
        lower: |b, a, _| Ok(Some(b.param_deriv(one(&a[0]), true))),
    },
    Builtin {
        name: "calculatenormal",
        ports: &[p("P", Is(Point), Required)],
        out: OutTy::Is(Normal),
        scope: Scope::Any,
        lower: |b, a, _| Ok(Some(b.calculatenormal(one(&a[0])))),
    },
    Builtin {
        name: "area",
        ports: &[p("P", Is(Point), G("P"))],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let (dx, dy) = (b.deriv(one(&a[0]), Axis::X), b.deriv(one(&a[0]), Axis::Y));
            let c = b.op(Op::Cross, &[dx, dy]);
            Ok(Some(b.op(Op::Length, &[c])))
        },
    },
    Builtin {
        // Blinn's bump mapping (SIGGRAPH 1978; Foley Eq. 16.23): the normal of the
        // surface P + height·N̂, to first order,
        //   N' = Pu × Pv + Fu (N̂ × Pv) − Fv (N̂ × Pu),
        // with Fu, Fv the derivatives of the height along u and v; unit length, on
        // the side of N.
        name: "bump",
        ports: &[
            p("height", Is(Float), Required),
            p("N", Is(Normal), G("N")),
            p("dPdu", Is(Vector), G("dPdu")),
            p("dPdv", Is(Vector), G("dPdv")),
        ],
        out: OutTy::Is(Normal),
        scope: Scope::Any,
        lower: |b, a, _| {
            let h = one(&a[0]);
            let (n, pu, pv) = (one(&a[1]), one(&a[2]), one(&a[3]));
            let fu = b.param_deriv(h, false);
            let fv = b.param_deriv(h, true);
            let nh = b.op(Op::Normalize, &[n]);
            let c = b.op(Op::Cross, &[pu, pv]);
            let a1 = b.op(Op::Cross, &[nh, pv]);
            let a2 = b.op(Op::Cross, &[nh, pu]);
            let t1 = b.op(Op::Mul, &[fu, a1]);
            let t2 = b.op(Op::Mul, &[fv, a2]);
            let d = b.op(Op::Sub, &[t1, t2]);
            let np = b.op(Op::Add, &[c, d]);
            let unit = b.op(Op::Normalize, &[np]);
            // On N's side: faceforward(unit, −N, unit) negates unit where unit·N < 0.
            let neg = b.op(Op::Neg, &[n]);
            Ok(Some(b.op(Op::FaceForward, &[unit, neg, unit])))
        },
    },
    Builtin {
        // Kay & Greenberg's normal-dependent transparency (Foley Eq. 16.27): a
        // surface seen edge-on transmits less,
        //   kt = kt_min + (kt_max − kt_min)·(1 − (1 − |N̂·Î|)^m).
        name: "kaygreenberg",
        ports: &[
            p("N", Is(Normal), G("N")),
            p("I", Is(Vector), G("I")),
            p("tmin", Is(Float), F(0.0)),
            p("tmax", Is(Float), F(1.0)),
            p("m", Is(Float), F(1.0)),
        ],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let nn = b.op(Op::Normalize, &[one(&a[0])]);
            let ii = b.op(Op::Normalize, &[one(&a[1])]);
            let d = b.op(Op::Dot, &[nn, ii]);
            let c = b.op(Op::Abs, &[d]);
            let unit = b.f(1.0);
            let grazing = b.op(Op::Sub, &[unit, c]);
            let p = b.op(Op::Pow, &[grazing, one(&a[4])]);
            let q = b.op(Op::Sub, &[unit, p]);
            let range = b.op(Op::Sub, &[one(&a[3]), one(&a[2])]);
            let t = b.op(Op::Mul, &[range, q]);
            Ok(Some(b.op(Op::Add, &[one(&a[2]), t])))
        },
    },
    // --- lights
    Builtin {
        // Foley Eq. 16.8: min(1 / (c1 + c2·d + c3·d²), 1).
        name: "attenuation",
        ports: &[
            p("d", Is(Float), Required),
            p("c1", Is(Float), F(1.0)),
            p("c2", Is(Float), F(0.0)),
            p("c3", Is(Float), F(0.0)),
        ],
        out: OutTy::Is(Float),
        scope: Scope::Any,
        lower: |b, a, _| {
            let d = one(&a[0]);
            let d2 = b.op(Op::Mul, &[d, d]);
            let t2 = b.op(Op::Mul, &[one(&a[3]), d2]);
            let t1 = b.op(Op::Mul, &[one(&a[2]), d]);
            let s = b.op(Op::Add, &[one(&a[1]), t1]);
            let denom = b.op(Op::Add, &[s, t2]);
            let unit = b.f(1.0);
            let inv = b.op(Op::Div, &[unit, denom]);
            let far = b.op(Op::Less, &[unit, denom]);
            Ok(Some(b.op(Op::Select, &[far, inv, unit])))
        },
    },
    // --- output nodes
    Builtin {
        name: "surface",
        ports: &[p("Ci", Is(Color), Required), p("Oi", Is(Color), G("Os"))],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Surface),
        lower: output_node,
    },
    Builtin {
        name: "displacement",
        ports: &[p("P", Is(Point), G("P")), p("N", Is(Normal), G("N"))],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Displacement),
        lower: output_node,
    },
    Builtin {
        name: "atmosphere",
        ports: &[p("Ci", Is(Color), G("Ci")), p("Oi", Is(Color), G("Oi"))],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Atmosphere),
        lower: output_node,
    },
    Builtin {
        name: "illuminate",
        ports: &[
            p("from", Is(Point), Required),
            p("axis", Is(Vector), Optional),
            p("angle", Is(Float), Optional),
            p("Cl", Is(Color), Required),
            FLAPS[0],
            FLAPS[1],
        ],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Light),
        lower: output_node,
    },
    Builtin {
        name: "solar",
        ports: &[
            p("axis", Is(Vector), Required),
            p("Cl", Is(Color), Required),
            FLAPS[0],
            FLAPS[1],
        ],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Light),
        lower: output_node,
    },
    Builtin {
        name: "ambientlight",
        ports: &[p("Cl", Is(Color), Required)],
        out: OutTy::None,
        scope: Scope::Output(ShaderKind::Light),
        lower: output_node,
    },
];

pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

pub fn is_builtin(name: &str) -> bool {
    builtin(name).is_some()
}

/// The global a scene file names, and the shader kinds that have it.
pub fn global_by_name(name: &str) -> Option<(super::program::Global, &'static [ShaderKind])> {
    use super::program::Global as G;
    use ShaderKind::*;
    const SURF: &[ShaderKind] = &[Surface, Displacement];
    const SURF_ATMOS: &[ShaderKind] = &[Surface, Displacement, Atmosphere];
    const ALL: &[ShaderKind] = &[Surface, Displacement, Light, Atmosphere];
    Some(match name {
        "P" => (G::P, SURF_ATMOS),
        "N" => (G::N, SURF),
        "Ng" => (G::Ng, SURF),
        "I" => (G::I, SURF_ATMOS),
        "E" => (G::E, ALL),
        "s" => (G::S, SURF),
        "t" => (G::T, SURF),
        "u" => (G::U, SURF),
        "v" => (G::V, SURF),
        "du" => (G::Du, SURF),
        "dv" => (G::Dv, SURF),
        "dPdu" => (G::DPdu, SURF),
        "dPdv" => (G::DPdv, SURF),
        "Cs" => (G::Cs, SURF),
        "Os" => (G::Os, SURF),
        "Ps" => (G::Ps, &[Light]),
        "L" => (G::L, &[Light]),
        "Ci" => (G::Ci, &[Atmosphere]),
        "Oi" => (G::Oi, &[Atmosphere]),
        _ => return None,
    })
}

/// The declared type of a global.
pub fn global_type(name: &str) -> ShaderType {
    match name {
        "P" | "E" | "Ps" => Point,
        "N" | "Ng" => Normal,
        "I" | "dPdu" | "dPdv" | "L" => Vector,
        "Cs" | "Os" | "Ci" | "Oi" => Color,
        _ => Float,
    }
}

/// Names of all globals (for error messages).
pub const GLOBAL_NAMES: &[&str] = &[
    "P", "N", "Ng", "I", "E", "s", "t", "u", "v", "du", "dv", "dPdu", "dPdv", "Cs", "Os", "Ps",
    "L", "Ci", "Oi",
];
