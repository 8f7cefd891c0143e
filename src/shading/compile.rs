//! Shade tree → [`Program`]: type checking, lowering, optimisation.
//!
//! The compiler walks the graph from every node (so errors in unused nodes are still
//! reported), type-checks each node's inputs against its signature and lowers it
//! through a [`Builder`] that optimises as it emits (value numbering, as in OSL's
//! runtime optimiser):
//!
//! * **constant folding** — an instruction whose operands are all constants is
//!   evaluated at compile time by the batch evaluator itself, so folded and run-time
//!   results agree to the bit;
//! * **algebraic identities** — x + 0, x · 1, x · 0, normalize of a unit global,
//!   double negation, select and mix with a constant choice;
//! * **common subexpressions** — an instruction identical to an earlier one (same
//!   operation, same operands; commutative operands sorted) is the earlier one;
//! * **derivatives** by forward-mode differentiation: `Dx(e)` lowers to instructions
//!   computing ∂e/∂x from the screen derivatives of the globals, which the hiders
//!   provide only when a live instruction reads them.
//!
//! Finally instructions that no output depends on are removed (dead code), and the
//! globals the rest read become the program's [`Needs`]. Nodes from which no path
//! leads to the output are counted as dead nodes.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::Vec3;

use super::graph::{Graph, Input, Loc, Node};
use super::nodes::{self, Builtin, Dflt, OutTy, PortTy, Scope};
use super::program::{
    CompileStats, Emission, Flaps, Global, Instr, Needs, Op, Operand, Program, XformKind,
};
use super::registry::{NodeKernel, NodeRegistry, PortSpec};
use super::texture::{ColorSpace, Texture, TextureCache};
use super::types::{ShaderKind, ShaderType, Value};
use crate::error::Error;

/// Screen axis of a derivative.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
}

/// An input bound to a value, as a node's lowering sees it.
#[derive(Clone, Debug)]
pub enum Bound {
    One(Operand, ShaderType),
    List(Vec<(Operand, ShaderType)>),
    Str(Arc<str>),
    Absent,
}

/// Step of the finite differences used for operations without an analytic
/// derivative (a fraction of a pixel: the derivative inputs are per pixel).
const FD_STEP: f32 = 1.0 / 16.0;

struct BInstr {
    op: Op,
    args: Vec<Operand>,
    lanes: u8,
}

/// Emits instructions, optimising as it goes (see the module documentation).
pub struct Builder {
    instrs: Vec<BInstr>,
    consts: Vec<Value>,
    cse: HashMap<(String, Vec<Operand>), Operand>,
    derivs: HashMap<(Operand, Axis), Operand>,
    stats: CompileStats,
    /// Where texture names resolve, and the scene's textures.
    textures: Option<TexCtx>,
    /// The node being lowered (for the errors of what it creates).
    pub(crate) loc: Option<Loc>,
}

/// Where a graph's texture names resolve: a folder and the scene's texture cache.
#[derive(Clone)]
pub struct TexCtx {
    pub dir: std::path::PathBuf,
    pub cache: Arc<TextureCache>,
}

fn lanes_of_value(v: &Value) -> u8 {
    v.ty().lanes() as u8
}

fn commutative(op: &Op) -> bool {
    matches!(op, Op::Add | Op::Mul | Op::Min | Op::Max | Op::Dot)
}

/// Whether an operation may be evaluated at compile time: everything that depends
/// on its operands only (not on the lights, the coordinate systems or an impure
/// kernel).
fn foldable(op: &Op) -> bool {
    match op {
        Op::Transform { .. } | Op::Texture(_) | Op::Environment(_) | Op::Shadow(_) => false,
        Op::Custom(k) => k.pure(),
        o => !o.reads_lights(),
    }
}

impl Builder {
    pub fn new() -> Builder {
        Builder {
            instrs: Vec::new(),
            consts: Vec::new(),
            cse: HashMap::new(),
            derivs: HashMap::new(),
            stats: CompileStats::default(),
            textures: None,
            loc: None,
        }
    }

    /// The texture `name` (resolved against the graph's folder) in colour space
    /// `cs` — not opened (the scene opens the textures of live nodes).
    pub fn texture(&mut self, name: &str, cs: ColorSpace) -> Arc<Texture> {
        let ctx = self.textures.get_or_insert_with(|| TexCtx {
            dir: std::path::PathBuf::from("."),
            cache: Arc::new(TextureCache::default()),
        });
        ctx.cache.get(&ctx.dir, name, cs)
    }

    /// A constant (deduplicated).
    pub fn konst(&mut self, v: Value) -> Operand {
        let same = |a: &Value| match (a, &v) {
            (Value::Float(x), Value::Float(y)) => x.to_bits() == y.to_bits(),
            (Value::Triple(t, x), Value::Triple(u, y)) => {
                t == u && x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits)
            }
            (Value::Str(a), Value::Str(b)) => a == b,
            _ => false,
        };
        if let Some(i) = self.consts.iter().position(same) {
            return Operand::Const(i as u32);
        }
        self.consts.push(v);
        Operand::Const(self.consts.len() as u32 - 1)
    }

    pub fn f(&mut self, x: f32) -> Operand {
        self.konst(Value::Float(x))
    }

    fn zero(&mut self, lanes: u8) -> Operand {
        if lanes == 3 {
            self.konst(Value::Triple(ShaderType::Vector, Vec3::ZERO))
        } else {
            self.f(0.0)
        }
    }

    pub fn constant(&self, o: Operand) -> Option<&Value> {
        match o {
            Operand::Const(c) => Some(&self.consts[c as usize]),
            _ => None,
        }
    }

    fn is_const(&self, o: Operand, x: f32) -> bool {
        match self.constant(o) {
            Some(Value::Float(v)) => *v == x,
            Some(Value::Triple(_, v)) => *v == Vec3::splat(x),
            _ => false,
        }
    }

    pub fn lanes(&self, o: Operand) -> u8 {
        match o {
            Operand::Const(c) => lanes_of_value(&self.consts[c as usize]),
            Operand::Global(g) => g.lanes() as u8,
            Operand::Reg(r) => self.instrs[r as usize].lanes,
        }
    }

    fn out_lanes(&self, op: &Op, args: &[Operand]) -> u8 {
        let max = |a: &[Operand]| a.iter().map(|&o| self.lanes(o)).max().unwrap_or(1);
        match op {
            Op::Dot
            | Op::Length
            | Op::Comp(_)
            | Op::Noise(1)
            | Op::Turbulence(_)
            | Op::Less
            | Op::Shadow(_) => 1,
            Op::Cross
            | Op::Normalize
            | Op::Make3
            | Op::FaceForward
            | Op::Reflect
            | Op::Refract
            | Op::Transform { .. }
            | Op::Noise(_)
            | Op::NoiseGrad
            | Op::Ambient
            | Op::Diffuse
            | Op::Specular
            | Op::Phong
            | Op::Blinn
            | Op::CookTorrance { .. }
            | Op::Environment(_) => 3,
            Op::Texture(t) => {
                if t.channel.is_some() {
                    1
                } else {
                    3
                }
            }
            Op::Spline => max(&args[1..]),
            Op::Select => max(&args[1..]),
            Op::Custom(k) => k.output().lanes() as u8,
            _ => max(args),
        }
    }

    /// `op(args)`, folded, simplified or merged where possible.
    pub fn op(&mut self, op: Op, args: &[Operand]) -> Operand {
        let lanes = self.out_lanes(&op, args);
        if let Some(o) = self.simplify(&op, args, lanes) {
            return o;
        }
        if foldable(&op) && args.iter().all(|a| matches!(a, Operand::Const(_))) {
            let vals: Vec<Value> = args
                .iter()
                .map(|a| self.constant(*a).expect("constant").clone())
                .collect();
            let r = super::eval::fold(&op, &vals, lanes as usize);
            self.stats.folded += 1;
            return if lanes == 3 {
                self.konst(Value::Triple(
                    ShaderType::Vector,
                    Vec3::new(r[0], r[1], r[2]),
                ))
            } else {
                self.f(r[0])
            };
        }
        let mut key_args = args.to_vec();
        if commutative(&op) {
            key_args.sort_by_key(|o| format!("{o:?}"));
        }
        let key = op.cse_key().map(|k| (k, key_args));
        if let Some(k) = &key {
            if let Some(&o) = self.cse.get(k) {
                self.stats.merged += 1;
                return o;
            }
        }
        self.instrs.push(BInstr {
            op,
            args: args.to_vec(),
            lanes,
        });
        let o = Operand::Reg(self.instrs.len() as u32 - 1);
        if let Some(k) = key {
            self.cse.insert(k, o);
        }
        o
    }

    /// Algebraic identities (results keep the operation's lane count by
    /// broadcasting, which every consumer applies).
    fn simplify(&mut self, op: &Op, a: &[Operand], lanes: u8) -> Option<Operand> {
        let same_lanes = |b: &Builder, o: Operand| b.lanes(o) == lanes;
        match op {
            Op::Add if self.is_const(a[1], 0.0) && same_lanes(self, a[0]) => Some(a[0]),
            Op::Add if self.is_const(a[0], 0.0) && same_lanes(self, a[1]) => Some(a[1]),
            Op::Sub if self.is_const(a[1], 0.0) && same_lanes(self, a[0]) => Some(a[0]),
            Op::Sub if self.is_const(a[0], 0.0) && same_lanes(self, a[1]) => {
                Some(self.op(Op::Neg, &[a[1]]))
            }
            Op::Mul if self.is_const(a[1], 1.0) && same_lanes(self, a[0]) => Some(a[0]),
            Op::Mul if self.is_const(a[0], 1.0) && same_lanes(self, a[1]) => Some(a[1]),
            Op::Mul if self.is_const(a[0], 0.0) || self.is_const(a[1], 0.0) => {
                Some(self.zero(lanes))
            }
            Op::Div if self.is_const(a[1], 1.0) && same_lanes(self, a[0]) => Some(a[0]),
            Op::Div if self.is_const(a[0], 0.0) => Some(self.zero(lanes)),
            Op::Neg => match a[0] {
                Operand::Reg(r) if matches!(self.instrs[r as usize].op, Op::Neg) => {
                    Some(self.instrs[r as usize].args[0])
                }
                _ => None,
            },
            // N and Ng are unit by the batch contract; a normalised value stays so.
            Op::Normalize => match a[0] {
                Operand::Global(Global::N | Global::Ng) => Some(a[0]),
                Operand::Reg(r) if matches!(self.instrs[r as usize].op, Op::Normalize) => {
                    Some(a[0])
                }
                _ => None,
            },
            Op::Select => match self.constant(a[0]) {
                Some(Value::Float(c)) => Some(if *c > 0.0 { a[1] } else { a[2] }),
                _ => None,
            },
            Op::Mix if self.is_const(a[2], 0.0) && same_lanes(self, a[0]) => Some(a[0]),
            Op::Mix if self.is_const(a[2], 1.0) && same_lanes(self, a[1]) => Some(a[1]),
            _ => None,
        }
    }

    /// ∂x/∂(screen x or y), by the chain rule through the instructions defining x.
    pub fn deriv(&mut self, x: Operand, axis: Axis) -> Operand {
        if let Some(&d) = self.derivs.get(&(x, axis)) {
            return d;
        }
        let d = match x {
            Operand::Const(_) => self.zero(self.lanes(x)),
            Operand::Global(g) => match g.derivative(axis == Axis::Y) {
                Some(dg) => Operand::Global(dg),
                None => self.zero(g.lanes() as u8),
            },
            Operand::Reg(r) => self.deriv_instr(r, axis),
        };
        self.derivs.insert((x, axis), d);
        d
    }

    fn deriv_instr(&mut self, r: u32, axis: Axis) -> Operand {
        let (op, a) = {
            let i = &self.instrs[r as usize];
            (i.op.clone(), i.args.clone())
        };
        let me = Operand::Reg(r);
        let d = |b: &mut Builder, k: usize| b.deriv(a[k], axis);
        macro_rules! o {
            ($op:expr, $($x:expr),*) => { self.op($op, &[$($x),*]) };
        }
        match op {
            Op::Neg => {
                let da = d(self, 0);
                o!(Op::Neg, da)
            }
            Op::Add | Op::Sub => {
                let (da, db) = (d(self, 0), d(self, 1));
                o!(op, da, db)
            }
            Op::Mul => {
                let (da, db) = (d(self, 0), d(self, 1));
                let (x, y) = (o!(Op::Mul, da, a[1]), o!(Op::Mul, a[0], db));
                o!(Op::Add, x, y)
            }
            Op::Div => {
                // (da − (a/b)·db) / b
                let (da, db) = (d(self, 0), d(self, 1));
                let t = o!(Op::Mul, me, db);
                let n = o!(Op::Sub, da, t);
                o!(Op::Div, n, a[1])
            }
            Op::Abs => {
                let (s, da) = (o!(Op::Sign, a[0]), d(self, 0));
                o!(Op::Mul, s, da)
            }
            Op::Sqrt => {
                let two = self.f(2.0);
                let (da, t) = (d(self, 0), o!(Op::Mul, two, me));
                o!(Op::Div, da, t)
            }
            Op::Floor | Op::Ceil | Op::Sign | Op::Step | Op::Less => self.zero(self.lanes(me)),
            Op::Sin => {
                let (c, da) = (o!(Op::Cos, a[0]), d(self, 0));
                o!(Op::Mul, c, da)
            }
            Op::Cos => {
                let (s, da) = (o!(Op::Sin, a[0]), d(self, 0));
                let t = o!(Op::Mul, s, da);
                o!(Op::Neg, t)
            }
            Op::Exp => {
                let da = d(self, 0);
                o!(Op::Mul, me, da)
            }
            Op::Log => {
                let da = d(self, 0);
                o!(Op::Div, da, a[0])
            }
            Op::Pow => {
                // b·a^(b−1)·da + a^b·ln a·db
                let (da, db) = (d(self, 0), d(self, 1));
                let one = self.f(1.0);
                let bm1 = o!(Op::Sub, a[1], one);
                let p = o!(Op::Pow, a[0], bm1);
                let bp = o!(Op::Mul, a[1], p);
                let t1 = o!(Op::Mul, bp, da);
                let ln = o!(Op::Log, a[0]);
                let rl = o!(Op::Mul, me, ln);
                let t2 = o!(Op::Mul, rl, db);
                o!(Op::Add, t1, t2)
            }
            Op::Min | Op::Max => {
                let (da, db) = (d(self, 0), d(self, 1));
                let lt = o!(Op::Less, a[0], a[1]);
                if matches!(op, Op::Min) {
                    o!(Op::Select, lt, da, db)
                } else {
                    o!(Op::Select, lt, db, da)
                }
            }
            Op::Mod => {
                // a − b·⌊a/b⌋: da − db·⌊a/b⌋
                let (da, db) = (d(self, 0), d(self, 1));
                let q = o!(Op::Div, a[0], a[1]);
                let fq = o!(Op::Floor, q);
                let t = o!(Op::Mul, db, fq);
                o!(Op::Sub, da, t)
            }
            Op::Mix => {
                // mix(da, db, t) + (b − a)·dt
                let (da, db, dt) = (d(self, 0), d(self, 1), d(self, 2));
                let m = o!(Op::Mix, da, db, a[2]);
                let ba = o!(Op::Sub, a[1], a[0]);
                let t = o!(Op::Mul, ba, dt);
                o!(Op::Add, m, t)
            }
            Op::Clamp => {
                let (dx, dlo, dhi) = (d(self, 0), d(self, 1), d(self, 2));
                let below = o!(Op::Less, a[0], a[1]);
                let above = o!(Op::Less, a[2], a[0]);
                let inner = o!(Op::Select, above, dhi, dx);
                o!(Op::Select, below, dlo, inner)
            }
            Op::Smoothstep => {
                // s = 3t² − 2t³, t = (x − e0)/(e1 − e0) clamped: ds = 6t(1 − t)·dt,
                // dt = (dx − de0 − t·(de1 − de0)) / (e1 − e0).
                let (de0, de1, dx) = (d(self, 0), d(self, 1), d(self, 2));
                let w = o!(Op::Sub, a[1], a[0]);
                let xe = o!(Op::Sub, a[2], a[0]);
                let t0 = o!(Op::Div, xe, w);
                let (zero, one, six) = (self.f(0.0), self.f(1.0), self.f(6.0));
                let t = o!(Op::Clamp, t0, zero, one);
                let omt = o!(Op::Sub, one, t);
                let tt = o!(Op::Mul, t, omt);
                let ds = o!(Op::Mul, six, tt);
                let dw = o!(Op::Sub, de1, de0);
                let tdw = o!(Op::Mul, t, dw);
                let n0 = o!(Op::Sub, dx, de0);
                let n = o!(Op::Sub, n0, tdw);
                let dt = o!(Op::Div, n, w);
                o!(Op::Mul, ds, dt)
            }
            Op::Select => {
                let (da, db) = (d(self, 1), d(self, 2));
                o!(Op::Select, a[0], da, db)
            }
            Op::Dot => {
                let (da, db) = (d(self, 0), d(self, 1));
                let (x, y) = (o!(Op::Dot, da, a[1]), o!(Op::Dot, a[0], db));
                o!(Op::Add, x, y)
            }
            Op::Cross => {
                let (da, db) = (d(self, 0), d(self, 1));
                let (x, y) = (o!(Op::Cross, da, a[1]), o!(Op::Cross, a[0], db));
                o!(Op::Add, x, y)
            }
            Op::Length => {
                let da = d(self, 0);
                let t = o!(Op::Dot, a[0], da);
                o!(Op::Div, t, me)
            }
            Op::Normalize => {
                // (da − n (n·da)) / |a|
                let da = d(self, 0);
                let nd = o!(Op::Dot, me, da);
                let t = o!(Op::Mul, me, nd);
                let num = o!(Op::Sub, da, t);
                let len = o!(Op::Length, a[0]);
                o!(Op::Div, num, len)
            }
            Op::Comp(i) => {
                let da = d(self, 0);
                o!(Op::Comp(i), da)
            }
            Op::Make3 => {
                let (dx, dy, dz) = (d(self, 0), d(self, 1), d(self, 2));
                o!(Op::Make3, dx, dy, dz)
            }
            Op::FaceForward => {
                // The sign is piecewise constant.
                let dn = d(self, 0);
                o!(Op::FaceForward, dn, a[1], a[2])
            }
            Op::Reflect => {
                // dI − 2 ((dI·N + I·dN) N + (I·N) dN)
                let (di, dn) = (d(self, 0), d(self, 1));
                let x = o!(Op::Dot, di, a[1]);
                let y = o!(Op::Dot, a[0], dn);
                let s = o!(Op::Add, x, y);
                let t1 = o!(Op::Mul, s, a[1]);
                let idn = o!(Op::Dot, a[0], a[1]);
                let t2 = o!(Op::Mul, idn, dn);
                let t = o!(Op::Add, t1, t2);
                let two = self.f(2.0);
                let t = o!(Op::Mul, two, t);
                o!(Op::Sub, di, t)
            }
            Op::Transform { kind, from, to } => {
                let da = d(self, 0);
                let kind = if kind == XformKind::Point {
                    XformKind::Vector
                } else {
                    kind
                };
                o!(Op::Transform { kind, from, to }, da)
            }
            Op::Noise(1) => {
                let g = o!(Op::NoiseGrad, a[0]);
                let dp = d(self, 0);
                o!(Op::Dot, g, dp)
            }
            // No closed form here: a finite difference along the operands' own
            // derivatives, (f(a + h·da) − f(a)) / h.
            _ => {
                let h = self.f(FD_STEP);
                let shifted: Vec<Operand> = (0..a.len())
                    .map(|k| {
                        let dk = d(self, k);
                        let s = o!(Op::Mul, dk, h);
                        o!(Op::Add, a[k], s)
                    })
                    .collect();
                let r2 = self.op(op, &shifted);
                let diff = o!(Op::Sub, r2, me);
                let inv = self.f(1.0 / FD_STEP);
                o!(Op::Mul, diff, inv)
            }
        }
    }

    /// RenderMan's `Du(x)` / `Dv(x)`: the derivative along the surface parameters,
    /// from the screen derivatives through the inverse Jacobian of (u, v).
    pub fn param_deriv(&mut self, x: Operand, v: bool) -> Operand {
        let (fx, fy) = (self.deriv(x, Axis::X), self.deriv(x, Axis::Y));
        let g = |g: Global| Operand::Global(g);
        let (ux, uy, vx, vy) = (
            g(Global::DxU),
            g(Global::DyU),
            g(Global::DxV),
            g(Global::DyV),
        );
        let a = self.op(Op::Mul, &[ux, vy]);
        let b = self.op(Op::Mul, &[uy, vx]);
        let det = self.op(Op::Sub, &[a, b]);
        let num = if v {
            // (fy·ux − fx·uy) / det
            let p = self.op(Op::Mul, &[fy, ux]);
            let q = self.op(Op::Mul, &[fx, uy]);
            self.op(Op::Sub, &[p, q])
        } else {
            // (fx·vy − fy·vx) / det
            let p = self.op(Op::Mul, &[fx, vy]);
            let q = self.op(Op::Mul, &[fy, vx]);
            self.op(Op::Sub, &[p, q])
        };
        self.op(Op::Div, &[num, det])
    }

    /// RenderMan's `calculatenormal(P)`: the normal of the surface the points P
    /// form, ∂P/∂x × ∂P/∂y, turned to the side of the geometric normal (the raster
    /// y axis points down, so the raw cross product's side depends on the view).
    pub fn calculatenormal(&mut self, p: Operand) -> Operand {
        let (dx, dy) = (self.deriv(p, Axis::X), self.deriv(p, Axis::Y));
        let c = self.op(Op::Cross, &[dx, dy]);
        let ng = self.op(Op::Neg, &[Operand::Global(Global::Ng)]);
        self.op(Op::FaceForward, &[c, ng, c])
    }

    /// Removes dead instructions and packs the program.
    fn finish(
        mut self,
        name: String,
        kind: ShaderKind,
        outputs: Vec<Operand>,
        emission: Emission,
        flaps: Option<Flaps>,
    ) -> Program {
        let n = self.instrs.len();
        let mut live = vec![false; n];
        let mark = |o: &Operand, live: &mut Vec<bool>| {
            if let Operand::Reg(r) = o {
                live[*r as usize] = true;
            }
        };
        for o in &outputs {
            mark(o, &mut live);
        }
        for r in (0..n).rev() {
            if live[r] {
                for a in self.instrs[r].args.clone() {
                    mark(&a, &mut live);
                }
            }
        }
        let mut remap = vec![u32::MAX; n];
        let mut instrs = Vec::new();
        let mut operands = Vec::new();
        let mut reg_lanes = Vec::new();
        let mut needs = Needs::NONE;
        let map = |o: Operand, remap: &[u32], needs: &mut Needs| match o {
            Operand::Reg(r) => Operand::Reg(remap[r as usize]),
            Operand::Global(g) => {
                *needs = needs.with(g);
                o
            }
            c => c,
        };
        let mut uses_lights = false;
        for (r, bi) in self.instrs.drain(..).enumerate() {
            if !live[r] {
                self.stats.dead_instrs += 1;
                continue;
            }
            remap[r] = reg_lanes.len() as u32;
            let start = operands.len() as u32;
            for a in &bi.args {
                operands.push(map(*a, &remap, &mut needs));
            }
            uses_lights |= bi.op.reads_lights();
            instrs.push(Instr {
                op: bi.op,
                dst: remap[r],
                args: (start, operands.len() as u32),
            });
            reg_lanes.push(bi.lanes);
        }
        // A light's shadow lookups cast towards where the light is.
        for i in &instrs {
            if let Op::Shadow(s) = &i.op {
                let _ = s.emission.set(emission);
            }
        }
        let outputs: Vec<Operand> = outputs
            .into_iter()
            .map(|o| map(o, &remap, &mut needs))
            .collect();
        // I and Ps are computed from P by the runtime.
        if needs.has(Global::I) || needs.has(Global::Ps) || uses_lights {
            needs = needs.with(Global::P);
        }
        let mut reg_base = Vec::with_capacity(reg_lanes.len());
        let mut total = 0u32;
        for &l in &reg_lanes {
            reg_base.push(total);
            total += u32::from(l);
        }
        let object_space = instrs.iter().any(|i| {
            matches!(i.op, Op::Transform { from, to, .. }
                if from == super::program::Space::Object || to == super::program::Space::Object)
        });
        let transforms = instrs.iter().any(|i| matches!(i.op, Op::Transform { .. }));
        Program {
            object_space,
            transforms,
            name,
            kind,
            instrs,
            operands,
            consts: self.consts,
            reg_lanes,
            reg_base,
            total_lanes: total,
            outputs,
            emission,
            flaps,
            needs,
            uses_lights,
            stats: self.stats,
        }
    }
}

impl Default for Builder {
    fn default() -> Self {
        Builder::new()
    }
}

/// A value with its type as the type checker sees it: `tuple` for a constant
/// written as three numbers, which adopts whatever triple type it meets.
#[derive(Clone, Copy, Debug)]
struct Typed {
    o: Operand,
    ty: ShaderType,
    tuple: bool,
}

enum Pre {
    One(Typed),
    List(Vec<Typed>),
    Str(Arc<str>),
    Absent,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum State {
    Fresh,
    Visiting,
    Done,
}

/// A parameter value given by a material, light or atmosphere entry.
#[derive(Clone, Debug)]
pub struct Override {
    pub name: String,
    pub value: Input,
    pub loc: Loc,
}

/// The node signature the compiler checks against: a built-in's, or a registered
/// kernel's.
enum Sig<'a> {
    Builtin(&'static Builtin),
    Custom(&'a Arc<dyn NodeKernel>, Vec<PortSpec>),
}

struct Compiler<'g> {
    graph: &'g Graph,
    registry: &'g NodeRegistry,
    params: HashMap<String, Value>,
    index: HashMap<&'g str, usize>,
    state: Vec<State>,
    result: Vec<Option<Typed>>,
    stack: Vec<usize>,
    b: Builder,
    /// The bound inputs of output nodes, by node index.
    outputs_of: HashMap<usize, Vec<Bound>>,
}

/// f64 from a file → f32, rejecting what f32 cannot hold.
fn f32_of(x: f64, loc: &Loc, what: &str) -> Result<f32, Error> {
    let y = x as f32;
    if !y.is_finite() {
        return Err(loc.err(format!("{what}: {x} is not a finite 32-bit number")));
    }
    Ok(y)
}

/// A constant written in a file, of type `ty` (or inferred when `None`).
pub fn value_of(
    input: &Input,
    ty: Option<ShaderType>,
    loc: &Loc,
    what: &str,
) -> Result<Value, Error> {
    let triple = |l: &[Input]| -> Result<Option<Vec3>, Error> {
        if l.len() != 3 {
            return Ok(None);
        }
        let mut v = [0f32; 3];
        for (k, x) in l.iter().enumerate() {
            match x {
                Input::Num(n) => v[k] = f32_of(*n, loc, what)?,
                _ => return Ok(None),
            }
        }
        Ok(Some(Vec3::from_array(v)))
    };
    if ty == Some(ShaderType::FloatList) {
        let items: &[Input] = match input {
            Input::List(l) => l,
            one => std::slice::from_ref(one),
        };
        let mut v = Vec::new();
        for x in items {
            match x {
                Input::Num(n) => v.push(f32_of(*n, loc, what)?),
                other => {
                    return Err(loc.err(format!(
                        "{what}: expected numbers, got {}",
                        other.describe()
                    )))
                }
            }
        }
        if v.is_empty() {
            return Err(loc.err(format!("{what}: the list is empty")));
        }
        return Ok(Value::List(Arc::from(v.as_slice())));
    }
    let got = match input {
        Input::Num(x) => Value::Float(f32_of(*x, loc, what)?),
        Input::List(l) => match triple(l)? {
            Some(v) => Value::Triple(ty.filter(|t| t.is_triple()).unwrap_or(ShaderType::Color), v),
            None => {
                return Err(loc.err(format!(
                    "{what}: expected a number or three numbers, got {}",
                    input.describe()
                )))
            }
        },
        Input::Str(s) => Value::Str(Arc::from(s.as_str())),
    };
    match ty {
        None => Ok(got),
        Some(t) => got
            .convert(t)
            .ok_or_else(|| loc.err(format!("{what}: expected {t}, got {}", got.ty()))),
    }
}

impl<'g> Compiler<'g> {
    fn kind(&self) -> ShaderKind {
        self.graph.kind
    }

    /// The value and type of node `i`, lowering it (and what it reads) first.
    fn node(&mut self, i: usize) -> Result<Typed, Error> {
        match self.state[i] {
            State::Done => {
                return self.result[i].ok_or_else(|| {
                    self.graph.nodes[i].loc.err(format!(
                        "node \"{}\" is an output node and cannot feed another node",
                        self.graph.nodes[i].name
                    ))
                })
            }
            State::Visiting => {
                let start = self.stack.iter().position(|&k| k == i).unwrap_or(0);
                let mut names: Vec<&str> = self.stack[start..]
                    .iter()
                    .map(|&k| self.graph.nodes[k].name.as_str())
                    .collect();
                names.push(&self.graph.nodes[i].name);
                return Err(self.graph.nodes[i]
                    .loc
                    .err(format!("cycle in the shade tree: {}", names.join(" → "))));
            }
            State::Fresh => {}
        }
        self.state[i] = State::Visiting;
        self.stack.push(i);
        let r = self.lower_node(i)?;
        self.stack.pop();
        self.state[i] = State::Done;
        self.result[i] = r;
        Ok(r.unwrap_or(Typed {
            o: Operand::Const(0),
            ty: ShaderType::Float,
            tuple: false,
        }))
    }

    /// Resolves a reference by name: a node, a parameter or a global.
    fn reference(&mut self, name: &str, loc: &Loc) -> Result<Typed, Error> {
        if let Some(&i) = self.index.get(name) {
            let t = self.node(i)?;
            if self.result[i].is_none() {
                return Err(loc.err(format!(
                    "node \"{name}\" is an output node and cannot feed another node"
                )));
            }
            return Ok(t);
        }
        if let Some(v) = self.params.get(name).cloned() {
            let ty = v.ty();
            return Ok(Typed {
                o: self.b.konst(v),
                ty,
                tuple: false,
            });
        }
        if let Some((g, kinds)) = nodes::global_by_name(name) {
            if !kinds.contains(&self.kind()) {
                return Err(loc.err(format!(
                    "global \"{name}\" is not available in {} shaders",
                    self.kind()
                )));
            }
            return Ok(Typed {
                o: Operand::Global(g),
                ty: nodes::global_type(name),
                tuple: false,
            });
        }
        Err(loc.err(format!(
            "\"{name}\" is not a node, parameter or global (globals: {})",
            nodes::GLOBAL_NAMES.join(", ")
        )))
    }

    /// One input as written, resolved against its port.
    fn input(
        &mut self,
        input: &Input,
        list: bool,
        string: bool,
        loc: &Loc,
        what: &str,
    ) -> Result<Pre, Error> {
        if string {
            return match input {
                Input::Str(s) => Ok(Pre::Str(match self.params.get(s.as_str()) {
                    Some(Value::Str(v)) => v.clone(),
                    _ => Arc::from(s.as_str()),
                })),
                other => Err(loc.err(format!(
                    "{what}: expected a string, got {}",
                    other.describe()
                ))),
            };
        }
        match input {
            Input::Num(x) => Ok(Pre::One(Typed {
                o: self.b.f(f32_of(*x, loc, what)?),
                ty: ShaderType::Float,
                tuple: false,
            })),
            Input::Str(s)
                if list && matches!(self.params.get(s.as_str()), Some(Value::List(_))) =>
            {
                let Some(Value::List(l)) = self.params.get(s.as_str()).cloned() else {
                    unreachable!()
                };
                Ok(Pre::List(
                    l.iter()
                        .map(|&x| Typed {
                            o: self.b.f(x),
                            ty: ShaderType::Float,
                            tuple: false,
                        })
                        .collect(),
                ))
            }
            Input::Str(s) => Ok(Pre::One(self.reference(s, loc)?)),
            Input::List(l) if list => {
                let mut out = Vec::new();
                for x in l {
                    match self.input(x, false, false, loc, what)? {
                        Pre::One(t) => out.push(t),
                        _ => return Err(loc.err(format!("{what}: lists cannot nest"))),
                    }
                }
                Ok(Pre::List(out))
            }
            Input::List(_) => {
                let v = value_of(input, None, loc, what)?;
                let ty = v.ty();
                Ok(Pre::One(Typed {
                    o: self.b.konst(v),
                    ty,
                    tuple: true,
                }))
            }
        }
    }

    fn lower_node(&mut self, i: usize) -> Result<Option<Typed>, Error> {
        let graph = self.graph;
        let node: &Node = &graph.nodes[i];
        let sig = match nodes::builtin(&node.ty) {
            Some(b) => Sig::Builtin(b),
            None => match self.registry.get(&node.ty) {
                Some(k) => Sig::Custom(k, k.inputs()),
                None => {
                    return Err(node.loc.err(format!(
                        "unknown node type \"{}\" (see docs/shading.md for the node types)",
                        node.ty
                    )))
                }
            },
        };
        if let Sig::Builtin(b) = &sig {
            match b.scope {
                Scope::Lit if !matches!(self.kind(), ShaderKind::Surface | ShaderKind::Atmosphere) => {
                    return Err(node.loc.err(format!(
                        "node type \"{}\" reads the lights: only surface and atmosphere shaders can use it",
                        b.name
                    )))
                }
                Scope::Light if self.kind() != ShaderKind::Light => {
                    return Err(node.loc.err(format!(
                        "node type \"{}\" belongs in light shaders (it looks towards the light)",
                        b.name
                    )))
                }
                Scope::Output(k) if k != self.kind() => {
                    return Err(node.loc.err(format!(
                        "\"{}\" is the output node of {k} shaders, not of {} shaders",
                        b.name,
                        self.kind()
                    )))
                }
                _ => {}
            }
        }
        // The ports: (name, type, default).
        let ports: Vec<(String, PortTy, Dflt, Option<Value>)> = match &sig {
            Sig::Builtin(b) => b
                .ports
                .iter()
                .map(|p| (p.name.to_string(), p.ty, p.dflt, None))
                .collect(),
            Sig::Custom(_, ps) => ps
                .iter()
                .map(|p| {
                    (
                        p.name.clone(),
                        PortTy::Is(p.ty),
                        if p.default.is_some() {
                            Dflt::Optional
                        } else {
                            Dflt::Required
                        },
                        p.default.clone(),
                    )
                })
                .collect(),
        };
        for (k, _, loc) in &node.inputs {
            if !ports.iter().any(|p| &p.0 == k) {
                let names: Vec<&str> = ports.iter().map(|p| p.0.as_str()).collect();
                return Err(loc.err(format!(
                    "node \"{}\" ({}) has no input \"{k}\" (inputs: {})",
                    node.name,
                    node.ty,
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )));
            }
        }
        let mut pre = Vec::new();
        for (name, ty, dflt, custom_default) in &ports {
            let what = format!("node \"{}\" input \"{name}\"", node.name);
            let is_str = *ty == PortTy::Is(ShaderType::String);
            let is_list = matches!(ty, PortTy::ListF | PortTy::ListT);
            let given = node.inputs.iter().find(|(k, _, _)| k == name);
            let v = match given {
                Some((_, input, loc)) => self.input(input, is_list, is_str, loc, &what)?,
                None => match (dflt, custom_default) {
                    (_, Some(v)) => {
                        let ty = v.ty();
                        if ty == ShaderType::String {
                            Pre::Str(Arc::from(v.as_str().unwrap_or("")))
                        } else {
                            Pre::One(Typed {
                                o: self.b.konst(v.clone()),
                                ty,
                                tuple: false,
                            })
                        }
                    }
                    (Dflt::Required, _) => {
                        return Err(node.loc.err(format!(
                            "node \"{}\" ({}) needs input \"{name}\"",
                            node.name, node.ty
                        )))
                    }
                    (Dflt::Optional, _) => Pre::Absent,
                    (Dflt::F(x), _) => Pre::One(Typed {
                        o: self.b.f(*x),
                        ty: ShaderType::Float,
                        tuple: false,
                    }),
                    (Dflt::V(v), _) => Pre::One(Typed {
                        o: self.b.konst(Value::Triple(ShaderType::Color, *v)),
                        ty: ShaderType::Color,
                        tuple: true,
                    }),
                    (Dflt::G(g), _) => Pre::One(self.reference(g, &node.loc)?),
                    (Dflt::S(s), _) => Pre::Str(Arc::from(*s)),
                },
            };
            pre.push(v);
        }
        // The generic type T: the first non-tuple triple among the T inputs, else a
        // colour if a tuple constant appears, else float.
        let t_inputs = ports
            .iter()
            .zip(&pre)
            .filter(|(p, _)| matches!(p.1, PortTy::T | PortTy::ListT))
            .flat_map(|(_, v)| match v {
                Pre::One(t) => vec![*t],
                Pre::List(l) => l.clone(),
                _ => vec![],
            })
            .collect::<Vec<_>>();
        let generic = t_inputs
            .iter()
            .find(|t| t.ty.is_triple() && !t.tuple)
            .map(|t| t.ty)
            .or_else(|| {
                t_inputs
                    .iter()
                    .any(|t| t.tuple)
                    .then_some(ShaderType::Color)
            })
            .unwrap_or(ShaderType::Float);
        let mut bound = Vec::new();
        for ((name, ty, _, _), v) in ports.iter().zip(pre) {
            let at = node
                .inputs
                .iter()
                .find(|(k, _, _)| k == name)
                .map_or(&node.loc, |(_, _, l)| l);
            let check = |t: &Typed, want: ShaderType| -> Result<(), Error> {
                let ok = if t.tuple {
                    want.is_triple()
                } else {
                    t.ty.converts_to(want)
                };
                if ok {
                    Ok(())
                } else {
                    Err(at.err(format!(
                        "node \"{}\" input \"{name}\": expected {want}, got {}",
                        node.name, t.ty
                    )))
                }
            };
            let b = match (ty, v) {
                (_, Pre::Absent) => Bound::Absent,
                (_, Pre::Str(s)) => Bound::Str(s),
                (PortTy::Is(want), Pre::One(t)) => {
                    check(&t, *want)?;
                    Bound::One(t.o, *want)
                }
                (PortTy::T, Pre::One(t)) => {
                    check(&t, generic)?;
                    Bound::One(t.o, generic)
                }
                (PortTy::Triple, Pre::One(t)) => {
                    if !(t.ty.is_triple() || t.tuple) {
                        return Err(at.err(format!(
                            "node \"{}\" input \"{name}\": expected a triple, got {}",
                            node.name, t.ty
                        )));
                    }
                    Bound::One(t.o, t.ty)
                }
                (PortTy::Geom, Pre::One(t)) => {
                    if !(t.ty.is_geometric() || t.tuple || t.ty == ShaderType::Float) {
                        return Err(at.err(format!(
                            "node \"{}\" input \"{name}\": expected a point, vector or normal, got {}",
                            node.name, t.ty
                        )));
                    }
                    Bound::One(
                        t.o,
                        if t.ty.is_geometric() {
                            t.ty
                        } else {
                            ShaderType::Vector
                        },
                    )
                }
                (PortTy::ListF, Pre::One(t)) => {
                    check(&t, ShaderType::Float)?;
                    Bound::List(vec![(t.o, ShaderType::Float)])
                }
                (PortTy::ListF, Pre::List(l)) => {
                    for t in &l {
                        check(t, ShaderType::Float)?;
                    }
                    Bound::List(l.iter().map(|t| (t.o, ShaderType::Float)).collect())
                }
                (PortTy::ListT, Pre::List(l)) => {
                    for t in &l {
                        check(t, generic)?;
                    }
                    Bound::List(l.iter().map(|t| (t.o, generic)).collect())
                }
                (PortTy::ListT, Pre::One(_)) => {
                    return Err(at.err(format!(
                        "node \"{}\" input \"{name}\": expected a list",
                        node.name
                    )))
                }
                (_, Pre::List(_)) => {
                    return Err(at.err(format!(
                        "node \"{}\" input \"{name}\": a list is not allowed here",
                        node.name
                    )))
                }
            };
            bound.push(b);
        }
        match sig {
            Sig::Builtin(b) => {
                let out = match b.out {
                    OutTy::None => {
                        self.outputs_of.insert(i, bound);
                        return Ok(None);
                    }
                    OutTy::Is(t) => t,
                    OutTy::T => generic,
                    OutTy::SameAs(k) => match &bound[k] {
                        Bound::One(_, t) => *t,
                        _ => generic,
                    },
                };
                self.b.loc = Some(node.loc.clone());
                let o = (b.lower)(&mut self.b, &bound, out)
                    .map_err(|m| node.loc.err(format!("node \"{}\": {m}", node.name)))?
                    .expect("value nodes lower to a value");
                Ok(Some(Typed {
                    o,
                    ty: out,
                    tuple: false,
                }))
            }
            Sig::Custom(k, _) => {
                let strings: Vec<&str> = bound
                    .iter()
                    .filter_map(|b| match b {
                        Bound::Str(s) => Some(&**s),
                        _ => None,
                    })
                    .collect();
                let kernel = match k.configure(&strings) {
                    Ok(Some(k2)) => k2,
                    Ok(None) => k.clone(),
                    Err(m) => return Err(node.loc.err(format!("node \"{}\": {m}", node.name))),
                };
                let args: Vec<Operand> = bound
                    .iter()
                    .filter_map(|b| match b {
                        Bound::One(o, _) => Some(*o),
                        _ => None,
                    })
                    .collect();
                if args.len() > super::eval::MAX_ARGS {
                    return Err(node.loc.err("too many inputs"));
                }
                let out = kernel.output();
                let o = self.b.op(Op::Custom(kernel), &args);
                Ok(Some(Typed {
                    o,
                    ty: out,
                    tuple: false,
                }))
            }
        }
    }
}

/// Compiles `graph` with parameter values `overrides` (their names must be the
/// graph's parameters). `registry` supplies node types beyond the built-ins.
pub fn compile(
    graph: &Graph,
    overrides: &[Override],
    registry: &NodeRegistry,
) -> Result<Program, Error> {
    compile_with(graph, overrides, registry, None)
}

/// [`compile`] with texture names resolved in `textures` (a scene's folder and
/// texture cache).
pub fn compile_with(
    graph: &Graph,
    overrides: &[Override],
    registry: &NodeRegistry,
    textures: Option<TexCtx>,
) -> Result<Program, Error> {
    // Parameters: declared defaults, then the overrides.
    let mut params = HashMap::new();
    let mut declared: HashMap<&str, ShaderType> = HashMap::new();
    for p in &graph.params {
        if nodes::global_by_name(&p.name).is_some() {
            return Err(p
                .loc
                .err(format!("parameter \"{}\" has the name of a global", p.name)));
        }
        let v = value_of(
            &p.default,
            p.ty,
            &p.loc,
            &format!("parameter \"{}\"", p.name),
        )?;
        declared.insert(&p.name, v.ty());
        params.insert(p.name.clone(), v);
    }
    for o in overrides {
        let Some(&ty) = declared.get(o.name.as_str()) else {
            let mut names: Vec<&str> = declared.keys().copied().collect();
            names.sort_unstable();
            return Err(o.loc.err(format!(
                "shader \"{}\" has no parameter \"{}\" (parameters: {})",
                graph.name,
                o.name,
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            )));
        };
        let v = value_of(
            &o.value,
            Some(ty),
            &o.loc,
            &format!("parameter \"{}\"", o.name),
        )?;
        params.insert(o.name.clone(), v);
    }
    let mut index = HashMap::new();
    for (i, n) in graph.nodes.iter().enumerate() {
        if params.contains_key(&n.name) || nodes::global_by_name(&n.name).is_some() {
            return Err(n.loc.err(format!(
                "node \"{}\" has the name of a parameter or global",
                n.name
            )));
        }
        index.insert(n.name.as_str(), i);
    }
    let (out_name, out_loc) = graph.output.clone().ok_or_else(|| {
        graph
            .loc
            .err(format!("shader \"{}\" has no `output` node", graph.name))
    })?;
    let out_i = *index
        .get(out_name.as_str())
        .ok_or_else(|| out_loc.err(format!("output \"{out_name}\" is not a node of the shader")))?;
    let mut c = Compiler {
        graph,
        registry,
        params,
        index,
        state: vec![State::Fresh; graph.nodes.len()],
        result: vec![None; graph.nodes.len()],
        stack: Vec::new(),
        b: Builder {
            textures,
            ..Builder::new()
        },
        outputs_of: HashMap::new(),
    };
    for i in 0..graph.nodes.len() {
        c.node(i)?;
    }
    let Some(bound) = c.outputs_of.remove(&out_i) else {
        return Err(out_loc.err(format!(
            "output \"{out_name}\" must be a {} output node ({})",
            graph.kind,
            match graph.kind {
                ShaderKind::Surface => "surface",
                ShaderKind::Displacement => "displacement",
                ShaderKind::Atmosphere => "atmosphere",
                ShaderKind::Light => "illuminate, solar or ambientlight",
            }
        )));
    };
    if let Some((&other, _)) = c.outputs_of.iter().next() {
        return Err(graph.nodes[other].loc.err(format!(
            "node \"{}\" is an output node but not the shader's output (\"{out_name}\")",
            graph.nodes[other].name
        )));
    }
    let onode = &graph.nodes[out_i];
    let val = |k: usize| match &bound[k] {
        Bound::One(o, _) => Some(*o),
        _ => None,
    };
    let konst = |b: &Builder, k: usize, what: &str| -> Result<Option<Vec3>, Error> {
        match val(k) {
            None => Ok(None),
            Some(o) => match b.constant(o) {
                Some(v) => Ok(v.as_triple()),
                None => Err(onode.loc.err(format!(
                    "input \"{what}\" of {} must be a constant (lights are placed at load time)",
                    onode.ty
                ))),
            },
        }
    };
    let (outputs, emission, flaps) = match graph.kind {
        ShaderKind::Surface | ShaderKind::Atmosphere | ShaderKind::Displacement => (
            vec![val(0).expect("defaulted"), val(1).expect("defaulted")],
            Emission::Ambient,
            None,
        ),
        ShaderKind::Light => {
            let flaps_at = |b: &Builder, k: usize| -> Result<Option<Flaps>, Error> {
                match (konst(b, k, "flaps_min")?, konst(b, k + 1, "flaps_max")?) {
                    (None, None) => Ok(None),
                    (Some(min), Some(max)) => Ok(Some(Flaps { min, max })),
                    _ => Err(onode
                        .loc
                        .err("give both flaps_min and flaps_max, or neither")),
                }
            };
            match onode.ty.as_str() {
                "ambientlight" => (vec![val(0).expect("required")], Emission::Ambient, None),
                "solar" => {
                    let axis = konst(&c.b, 0, "axis")?.expect("required");
                    let axis = axis
                        .try_normalize()
                        .ok_or_else(|| onode.loc.err("solar axis must not be zero"))?;
                    (
                        vec![val(1).expect("required")],
                        Emission::Solar { axis },
                        flaps_at(&c.b, 2)?,
                    )
                }
                _ => {
                    let from = konst(&c.b, 0, "from")?.expect("required");
                    let axis = konst(&c.b, 1, "axis")?;
                    let angle =
                        match val(2) {
                            None => None,
                            Some(o) => Some(c.b.constant(o).and_then(Value::as_float).ok_or_else(
                                || onode.loc.err("illuminate angle must be a constant"),
                            )?),
                        };
                    let cone = match (axis, angle) {
                        (None, None) => None,
                        (Some(a), Some(t)) => {
                            let a = a
                                .try_normalize()
                                .ok_or_else(|| onode.loc.err("illuminate axis must not be zero"))?;
                            if !(t > 0.0 && t <= std::f32::consts::PI) {
                                return Err(onode.loc.err(format!(
                                    "illuminate angle must be in (0, π] radians, got {t}"
                                )));
                            }
                            Some((a, t))
                        }
                        _ => return Err(onode.loc.err("give both axis and angle, or neither")),
                    };
                    (
                        vec![val(3).expect("required")],
                        Emission::Illuminate { from, cone },
                        flaps_at(&c.b, 4)?,
                    )
                }
            }
        }
    };
    // Dead nodes: those no path of references leads from to the output.
    let mut reach = vec![false; graph.nodes.len()];
    let mut todo = vec![out_i];
    while let Some(i) = todo.pop() {
        if std::mem::replace(&mut reach[i], true) {
            continue;
        }
        for (_, input, _) in &graph.nodes[i].inputs {
            let mut names = Vec::new();
            collect_refs(input, &mut names);
            for n in names {
                if let Some(&j) = c.index.get(n) {
                    todo.push(j);
                }
            }
        }
    }
    let mut b = c.b;
    b.stats.nodes = graph.nodes.len() as u32 - 1;
    b.stats.nodes_dead = reach.iter().filter(|r| !**r).count() as u32;
    Ok(b.finish(graph.name.clone(), graph.kind, outputs, emission, flaps))
}

fn collect_refs<'a>(input: &'a Input, out: &mut Vec<&'a str>) {
    match input {
        Input::Str(s) => out.push(s),
        Input::List(l) => l.iter().for_each(|x| collect_refs(x, out)),
        Input::Num(_) => {}
    }
}

/// Parses and compiles a shader file (for tests and tools).
pub fn compile_file(
    path: &Path,
    overrides: &[Override],
    registry: &NodeRegistry,
) -> Result<Program, Error> {
    let text = crate::scene::input::read_text(path)
        .map_err(|e| Error::Usage(format!("cannot read shader {}: {e}", path.display())))?;
    let g = super::graph::parse_graph_file(path, &text)?;
    compile(&g, overrides, registry)
}
