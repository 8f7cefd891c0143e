//! Compiled shaders: a flat instruction stream over registers (OSL / Cycles SVM
//! style), produced by [`super::compile`] and run by [`super::eval`].
//!
//! Registers are in static single assignment form: every instruction writes a fresh
//! register of 1 lane (float) or 3 lanes (colour and the geometric triples), and
//! reads constants, globals (the batch's shading inputs) or earlier registers. At run
//! time each register is a structure-of-arrays slice per lane over one chunk of the
//! batch, so an instruction is one plain loop per lane.

use std::fmt;
use std::sync::Arc;

use glam::Vec3;

use super::registry::NodeKernel;
use super::types::{ShaderKind, Value};

/// A shading input (RenderMan's global variables, §12.1), plus the screen
/// derivatives the hiders can provide. Each has a fixed lane count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Global {
    /// Surface position, world ("current") space.
    P,
    /// Shading normal (unit, as the surface is oriented — not turned to the eye).
    N,
    /// Geometric normal (unit).
    Ng,
    /// Incident ray direction P − E (not normalised).
    I,
    /// Eye position (uniform).
    E,
    /// Texture coordinates.
    S,
    T,
    /// Surface parameters.
    U,
    V,
    /// Parametric spacing between shaded points.
    Du,
    Dv,
    /// Surface derivatives along u and v.
    DPdu,
    DPdv,
    /// Surface colour and opacity.
    Cs,
    Os,
    /// Light shaders: the point being illuminated, and the vector from the light's
    /// position to it (`illuminate`) or its direction (`solar`).
    Ps,
    L,
    /// Atmosphere shaders: the surface's output.
    Ci,
    Oi,
    /// Screen derivatives (per raster pixel in x and y) of P, N, s, t, u and v.
    DxP,
    DyP,
    DxN,
    DyN,
    DxS,
    DyS,
    DxT,
    DyT,
    DxU,
    DyU,
    DxV,
    DyV,
}

impl Global {
    pub const ALL: [Global; 31] = [
        Global::P,
        Global::N,
        Global::Ng,
        Global::I,
        Global::E,
        Global::S,
        Global::T,
        Global::U,
        Global::V,
        Global::Du,
        Global::Dv,
        Global::DPdu,
        Global::DPdv,
        Global::Cs,
        Global::Os,
        Global::Ps,
        Global::L,
        Global::Ci,
        Global::Oi,
        Global::DxP,
        Global::DyP,
        Global::DxN,
        Global::DyN,
        Global::DxS,
        Global::DyS,
        Global::DxT,
        Global::DyT,
        Global::DxU,
        Global::DyU,
        Global::DxV,
        Global::DyV,
    ];

    pub fn lanes(self) -> usize {
        use Global::*;
        match self {
            S | T | U | V | Du | Dv | DxS | DyS | DxT | DyT | DxU | DyU | DxV | DyV => 1,
            _ => 3,
        }
    }

    /// The screen derivative of this global along x (`false`) or y (`true`), when
    /// it has one the batch can provide; `None` when the global is constant over
    /// the batch (its derivative is zero) or has none.
    pub fn derivative(self, y: bool) -> Option<Global> {
        use Global::*;
        let pair = match self {
            P | I | Ps => (DxP, DyP),
            N => (DxN, DyN),
            S => (DxS, DyS),
            T => (DxT, DyT),
            U => (DxU, DyU),
            V => (DxV, DyV),
            _ => return None,
        };
        Some(if y { pair.1 } else { pair.0 })
    }

    fn bit(self) -> u64 {
        1 << self as u8
    }
}

/// A set of globals: what a program reads, so hiders compute only those.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Needs(u64);

impl Needs {
    pub const NONE: Needs = Needs(0);

    pub fn with(self, g: Global) -> Needs {
        Needs(self.0 | g.bit())
    }

    pub fn has(self, g: Global) -> bool {
        self.0 & g.bit() != 0
    }

    pub fn union(self, o: Needs) -> Needs {
        Needs(self.0 | o.0)
    }

    /// Does any global in `gs` appear?
    pub fn any(self, gs: &[Global]) -> bool {
        gs.iter().any(|&g| self.has(g))
    }

    pub fn iter(self) -> impl Iterator<Item = Global> {
        Global::ALL.into_iter().filter(move |&g| self.has(g))
    }
}

/// Coordinate systems a transform node can name (RenderMan §4.1.1). Shading happens
/// in world space, which is also "current". "camera" is RenderMan's: eye at the
/// origin, x right, y up, z forward (left-handed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Space {
    World,
    Camera,
    Object,
}

impl Space {
    pub fn from_name(name: &str) -> Option<Space> {
        Some(match name {
            "world" | "current" | "common" => Space::World,
            "camera" | "eye" => Space::Camera,
            "object" | "shader" => Space::Object,
            _ => return None,
        })
    }
}

/// What a transform maps: a point (translates), a vector (does not) or a normal
/// (by the inverse transpose).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum XformKind {
    Point,
    Vector,
    Normal,
}

/// An instruction's operation. Element-wise operations broadcast a 1-lane operand
/// over 3 lanes (float promotion). Argument order is the node's input order.
#[derive(Clone)]
pub enum Op {
    // --- element-wise, one argument
    Neg,
    Abs,
    Sqrt,
    Floor,
    Ceil,
    Sin,
    Cos,
    Exp,
    Log,
    Sign,
    // --- element-wise, two arguments
    Add,
    Sub,
    Mul,
    Div,
    Min,
    Max,
    Pow,
    /// Floored modulo (RenderMan `mod`): a − b·⌊a/b⌋.
    Mod,
    /// step(edge, x): 0 where x < edge, else 1.
    Step,
    /// 1 where a < b, else 0.
    Less,
    // --- element-wise, three arguments
    /// mix(a, b, t) = a·(1 − t) + b·t.
    Mix,
    /// clamp(x, lo, hi).
    Clamp,
    /// smoothstep(e0, e1, x): 0 below e0, 1 above e1, Hermite 3x² − 2x³ between.
    Smoothstep,
    /// select(c, a, b): a where c > 0, else b.
    Select,
    // --- triples
    Dot,
    Cross,
    Length,
    Normalize,
    /// Component i of a triple.
    Comp(u8),
    /// Three floats into a triple.
    Make3,
    /// faceforward(N, I, Nref): N turned to oppose I, judged by Nref.
    FaceForward,
    /// reflect(I, N) = I − 2 (I·N) N.
    Reflect,
    /// refract(I, N, eta): RenderMan's refraction (zero at total internal reflection).
    Refract,
    Transform {
        kind: XformKind,
        from: Space,
        to: Space,
    },
    // --- procedural
    /// Perlin's gradient noise in [0, 1] of a point (lanes of output: 1 or 3).
    Noise(u8),
    /// The gradient of 1-lane noise (3 lanes), for derivatives and bump.
    NoiseGrad,
    /// Σ_k |2·noise(2^k·P) − 1| / 2^k over `octaves` (Perlin 1985's turbulence).
    Turbulence(u8),
    /// Catmull–Rom spline through the knots (args: t, then the knots).
    Spline,
    // --- illumination (Foley §16.1–16.2, §16.7)
    /// Σ of ambient lights' Cl.
    Ambient,
    /// diffuse(N) = Σ Cl · max(0, N·L) (Lambert, Eq. 16.9).
    Diffuse,
    /// specular(N, V, roughness, scale) = Σ Cl · (N·H)^(scale/roughness) (Blinn
    /// half-vector; RenderMan's `specular`).
    Specular,
    /// phong(N, V, n) = Σ Cl · (R·V)^n, R = reflect(−L, N) (Eq. 16.14).
    Phong,
    /// blinn(N, V, n) = Σ Cl · (N·H)^n (Eq. 16.17).
    Blinn,
    /// cooktorrance(N, V, ior, k, m₁, w₁, … ) (Eq. 16.39–16.47); `lobes` pairs of
    /// (m, w) follow the fixed arguments.
    CookTorrance {
        lobes: u8,
    },
    /// A texture lookup (args: s, t, ∂s/∂x, ∂t/∂x, ∂s/∂y, ∂t/∂y, blur, width).
    Texture(Arc<super::texture::TexOp>),
    /// An environment lookup (args: R, ∂R/∂x, ∂R/∂y, blur, width).
    Environment(Arc<super::texture::EnvOp>),
    /// A shadow lookup in a light shader (args: P, ∂P/∂x, ∂P/∂y): the fraction of
    /// the point's footprint the light does not reach.
    Shadow(Arc<super::shadow::ShadowOp>),
    /// A node type registered from Rust ([`super::registry`]).
    Custom(Arc<dyn NodeKernel>),
}

impl Op {
    /// A short name, for listings and errors.
    pub fn name(&self) -> String {
        match self {
            Op::Comp(i) => format!("comp{i}"),
            Op::Transform { kind, from, to } => format!("transform({kind:?} {from:?}→{to:?})"),
            Op::Noise(n) => format!("noise{n}"),
            Op::Turbulence(o) => format!("turbulence{o}"),
            Op::CookTorrance { lobes } => format!("cooktorrance{lobes}"),
            Op::Texture(t) => format!(
                "texture({}, {:?}, {:?}/{:?}, {:?})",
                t.texture.path.display(),
                t.filter,
                t.swrap,
                t.twrap,
                t.channel
            ),
            Op::Environment(e) => {
                format!("environment({}, {:?})", e.texture.path.display(), e.filter)
            }
            Op::Shadow(s) => format!("shadow({:?})", s.spec),
            Op::Custom(k) => k.name().to_string(),
            other => format!("{other:?}").to_lowercase(),
        }
    }

    /// Whether the result depends on the scene's lights.
    pub fn reads_lights(&self) -> bool {
        matches!(
            self,
            Op::Ambient
                | Op::Diffuse
                | Op::Specular
                | Op::Phong
                | Op::Blinn
                | Op::CookTorrance { .. }
        )
    }

    /// A key for merging identical instructions (common subexpressions); `None`
    /// for operations that must not be merged.
    pub fn cse_key(&self) -> Option<String> {
        match self {
            Op::Custom(k) if !k.pure() => None,
            Op::Custom(k) => Some(format!("custom:{}:{:p}", k.name(), Arc::as_ptr(k))),
            Op::Texture(t) => Some(format!("{}:{:p}", self.name(), Arc::as_ptr(&t.texture))),
            Op::Environment(e) => Some(format!("{}:{:p}", self.name(), Arc::as_ptr(&e.texture))),
            Op::Shadow(s) => Some(format!("shadow:{:p}", Arc::as_ptr(s))),
            other => Some(other.name()),
        }
    }
}

impl fmt::Debug for Op {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Op::Neg => "Neg",
            Op::Abs => "Abs",
            Op::Sqrt => "Sqrt",
            Op::Floor => "Floor",
            Op::Ceil => "Ceil",
            Op::Sin => "Sin",
            Op::Cos => "Cos",
            Op::Exp => "Exp",
            Op::Log => "Log",
            Op::Sign => "Sign",
            Op::Add => "Add",
            Op::Sub => "Sub",
            Op::Mul => "Mul",
            Op::Div => "Div",
            Op::Min => "Min",
            Op::Max => "Max",
            Op::Pow => "Pow",
            Op::Mod => "Mod",
            Op::Step => "Step",
            Op::Less => "Less",
            Op::Mix => "Mix",
            Op::Clamp => "Clamp",
            Op::Smoothstep => "Smoothstep",
            Op::Select => "Select",
            Op::Dot => "Dot",
            Op::Cross => "Cross",
            Op::Length => "Length",
            Op::Normalize => "Normalize",
            Op::Make3 => "Make3",
            Op::FaceForward => "FaceForward",
            Op::Reflect => "Reflect",
            Op::Refract => "Refract",
            Op::NoiseGrad => "NoiseGrad",
            Op::Spline => "Spline",
            Op::Ambient => "Ambient",
            Op::Diffuse => "Diffuse",
            Op::Specular => "Specular",
            Op::Phong => "Phong",
            Op::Blinn => "Blinn",
            other => return f.write_str(&other.name()),
        };
        f.write_str(s)
    }
}

/// Where an instruction reads a value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Operand {
    /// Index into [`Program::consts`].
    Const(u32),
    Global(Global),
    /// A register written by an earlier instruction.
    Reg(u32),
}

/// One instruction: `dst = op(args…)`.
#[derive(Clone, Debug)]
pub struct Instr {
    pub op: Op,
    pub dst: u32,
    /// Range into [`Program::operands`].
    pub args: (u32, u32),
}

/// How a light's emission is shaped (RenderMan `illuminate` / `solar`), with the
/// bounds the runtime uses to skip a light for a batch it cannot reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Emission {
    /// Contributes to `ambient()` only.
    Ambient,
    /// From a point: L = Ps − from; optionally only within `angle` (radians) of
    /// `axis` (unit) — RenderMan's `illuminate(from, axis, angle)`.
    Illuminate {
        from: Vec3,
        cone: Option<(Vec3, f32)>,
    },
    /// From a direction: L = axis (unit, the direction the light travels).
    Solar { axis: Vec3 },
}

/// Warn's flaps (Foley §16.1.6, Fig. 16.16): the light reaches only points inside
/// this world-space box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flaps {
    pub min: Vec3,
    pub max: Vec3,
}

/// How a program was optimised (reported by `--stats`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CompileStats {
    /// Nodes in the graph (not counting the output node).
    pub nodes: u32,
    /// Nodes no path leads from to the output: removed before lowering.
    pub nodes_dead: u32,
    /// Instructions evaluated at compile time (all operands constant).
    pub folded: u32,
    /// Instructions merged with an identical earlier one.
    pub merged: u32,
    /// Instructions lowered but unused by the outputs, removed.
    pub dead_instrs: u32,
}

/// A compiled shader.
#[derive(Clone, Debug)]
pub struct Program {
    pub name: String,
    pub kind: ShaderKind,
    pub instrs: Vec<Instr>,
    pub operands: Vec<Operand>,
    pub consts: Vec<Value>,
    /// Lanes of each register (1 or 3), and where its lanes start in a frame.
    pub reg_lanes: Vec<u8>,
    pub reg_base: Vec<u32>,
    pub total_lanes: u32,
    /// The results: surface and atmosphere [Ci, Oi]; displacement [P, N]; light [Cl].
    pub outputs: Vec<Operand>,
    /// Light shaders: how the light emits, and its flaps.
    pub emission: Emission,
    pub flaps: Option<Flaps>,
    /// Globals the program reads (directly or through derivatives).
    pub needs: Needs,
    /// Whether any instruction reads the scene's lights.
    pub uses_lights: bool,
    /// Whether any instruction transforms from or to "object" space (then a batch
    /// must hold points of one object).
    pub object_space: bool,
    /// Whether any instruction transforms between spaces (reads [`super::eval::Spaces`]).
    pub transforms: bool,
    pub stats: CompileStats,
}

impl Program {
    pub fn args(&self, i: &Instr) -> &[Operand] {
        &self.operands[i.args.0 as usize..i.args.1 as usize]
    }

    /// The constant an operand names, if it is one.
    pub fn constant(&self, o: Operand) -> Option<&Value> {
        match o {
            Operand::Const(c) => Some(&self.consts[c as usize]),
            _ => None,
        }
    }

    /// The textures the program reads, with the lines of their nodes.
    pub fn textures(
        &self,
    ) -> impl Iterator<Item = (&Arc<super::texture::Texture>, &super::graph::Loc)> {
        self.instrs.iter().filter_map(|i| match &i.op {
            Op::Texture(t) => Some((&t.texture, &t.loc)),
            Op::Environment(e) => Some((&e.texture, &e.loc)),
            _ => None,
        })
    }

    /// A readable listing (for `--stats` debugging and tests).
    pub fn listing(&self) -> String {
        let mut s = format!(
            "{} {} ({} instructions)\n",
            self.kind,
            self.name,
            self.instrs.len()
        );
        let show = |o: &Operand| match o {
            Operand::Const(c) => format!("{}", self.consts[*c as usize]),
            Operand::Global(g) => format!("{g:?}"),
            Operand::Reg(r) => format!("r{r}"),
        };
        for i in &self.instrs {
            let args: Vec<String> = self.args(i).iter().map(show).collect();
            s += &format!("  r{} = {:?}({})\n", i.dst, i.op, args.join(", "));
        }
        let outs: Vec<String> = self.outputs.iter().map(show).collect();
        s += &format!("  out {}\n", outs.join(", "));
        s
    }
}
