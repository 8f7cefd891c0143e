//! The batch evaluator: runs a [`Program`] over one chunk of a batch.
//!
//! A batch is processed in chunks of at most [`CHUNK`] points so that every register
//! (a slice per lane) stays in the first-level caches whatever the batch size. Each
//! instruction is one `match` on its operation followed by a plain loop per output
//! lane over the chunk — the dispatch is per instruction and chunk, never per point,
//! and the loops are over plain `f32` slices, which the compiler vectorises.
//! Constants and uniform globals are passed as single values ([`Lane::U`]); the
//! element-wise operations specialise their loops on which operands are uniform, the
//! others read splatted copies.
//!
//! Arithmetic follows OSL's "safe" conventions so that no input can produce a NaN:
//! division and modulo by zero give 0, `sqrt` and `log` clamp their argument, `pow`
//! of a negative base to a non-integer exponent gives 0, and normalising a zero
//! vector gives zero.

use glam::{Mat3, Vec3};

use super::brdf;
use super::noise;
use super::program::{Global, Op, Operand, Program, Space, XformKind};
use super::shadow::ShadowSource;
use super::types::Value;

/// Most points evaluated at once.
pub const CHUNK: usize = 256;

/// Most arguments of one instruction.
pub const MAX_ARGS: usize = 24;

/// One lane of an argument: a single value for the whole chunk, or one per point.
#[derive(Clone, Copy, Debug)]
pub enum Lane<'a> {
    U(f32),
    V(&'a [f32]),
}

/// An instruction's argument: 1 or 3 lanes.
#[derive(Clone, Copy, Debug)]
pub struct Arg<'a> {
    lanes: [Lane<'a>; 3],
    width: u8,
}

impl<'a> Arg<'a> {
    pub const ZERO: Arg<'static> = Arg {
        lanes: [Lane::U(0.0); 3],
        width: 1,
    };

    pub fn uniform1(x: f32) -> Arg<'a> {
        Arg {
            lanes: [Lane::U(x); 3],
            width: 1,
        }
    }

    pub fn uniform3(v: Vec3) -> Arg<'a> {
        Arg {
            lanes: [Lane::U(v.x), Lane::U(v.y), Lane::U(v.z)],
            width: 3,
        }
    }

    pub fn varying1(x: &'a [f32]) -> Arg<'a> {
        Arg {
            lanes: [Lane::V(x); 3],
            width: 1,
        }
    }

    pub fn varying3(v: [&'a [f32]; 3]) -> Arg<'a> {
        Arg {
            lanes: v.map(Lane::V),
            width: 3,
        }
    }

    /// 1 (float) or 3 (a triple).
    pub fn width(&self) -> usize {
        self.width as usize
    }

    /// Lane `k`; a 1-lane argument gives its lane for every k (float promotion).
    #[inline(always)]
    pub fn lane(&self, k: usize) -> Lane<'a> {
        self.lanes[if self.width == 1 { 0 } else { k }]
    }

    /// Whether every lane is a single value.
    pub fn is_uniform(&self) -> bool {
        self.lanes[..self.width()]
            .iter()
            .all(|l| matches!(l, Lane::U(_)))
    }

    /// Lane `k` at point `i` (convenient, not fast: for node kernels' slow paths).
    #[inline]
    pub fn at(&self, k: usize, i: usize) -> f32 {
        match self.lane(k) {
            Lane::U(x) => x,
            Lane::V(v) => v[i],
        }
    }

    /// The triple at point `i` (a float argument promoted).
    #[inline]
    pub fn vec3(&self, i: usize) -> Vec3 {
        Vec3::new(self.at(0, i), self.at(1, i), self.at(2, i))
    }

    /// The lanes as slices; every lane must be varying (the evaluator splats
    /// uniform arguments for the operations that call this).
    #[inline]
    fn slices(&self) -> [&'a [f32]; 3] {
        std::array::from_fn(|k| match self.lane(k) {
            Lane::V(v) => v,
            Lane::U(_) => unreachable!("splatted before use"),
        })
    }

    #[inline]
    fn slice(&self) -> &'a [f32] {
        self.slices()[0]
    }
}

/// The globals of one chunk, resolved to arguments (`None`: not provided).
#[derive(Clone, Copy)]
pub struct Inputs<'a> {
    pub g: [Option<Arg<'a>>; Global::ALL.len()],
}

impl<'a> Default for Inputs<'a> {
    fn default() -> Self {
        Inputs {
            g: [None; Global::ALL.len()],
        }
    }
}

impl<'a> Inputs<'a> {
    pub fn set(&mut self, g: Global, a: Arg<'a>) {
        self.g[g as usize] = Some(a);
    }

    pub fn get(&self, g: Global) -> Option<Arg<'a>> {
        self.g[g as usize]
    }
}

/// The coordinate systems of the chunk being shaded.
#[derive(Clone, Copy, Debug)]
pub struct Spaces {
    /// World → RenderMan camera space (left-handed, z forward).
    pub world_to_camera: glam::Mat4,
    pub camera_to_world: glam::Mat4,
    /// World → the object's own space, and back.
    pub world_to_object: glam::Mat4,
    pub object_to_world: glam::Mat4,
}

impl Default for Spaces {
    fn default() -> Self {
        Spaces {
            world_to_camera: glam::Mat4::IDENTITY,
            camera_to_world: glam::Mat4::IDENTITY,
            world_to_object: glam::Mat4::IDENTITY,
            object_to_world: glam::Mat4::IDENTITY,
        }
    }
}

impl Spaces {
    /// The matrix taking `from` coordinates to `to` coordinates.
    pub fn matrix(&self, from: Space, to: Space) -> glam::Mat4 {
        let to_world = match from {
            Space::World => glam::Mat4::IDENTITY,
            Space::Camera => self.camera_to_world,
            Space::Object => self.object_to_world,
        };
        let from_world = match to {
            Space::World => glam::Mat4::IDENTITY,
            Space::Camera => self.world_to_camera,
            Space::Object => self.world_to_object,
        };
        from_world * to_world
    }
}

/// A light's contribution to the chunk: the unit direction towards the light and
/// the light's colour arriving at each point (either may be one value for all).
#[derive(Clone, Debug, Default)]
pub struct LitLight {
    /// Contributes to `ambient()` only.
    pub ambient: bool,
    /// Skipped for this chunk (its bound proved it cannot reach the chunk).
    pub off: bool,
    pub l_varying: bool,
    pub l_u: Vec3,
    pub l_v: [Vec<f32>; 3],
    pub cl_varying: bool,
    pub cl_u: Vec3,
    pub cl_v: [Vec<f32>; 3],
}

impl LitLight {
    pub fn l(&self, n: usize) -> Arg<'_> {
        if self.l_varying {
            Arg::varying3(std::array::from_fn(|k| &self.l_v[k][..n]))
        } else {
            Arg::uniform3(self.l_u)
        }
    }

    pub fn cl(&self, n: usize) -> Arg<'_> {
        if self.cl_varying {
            Arg::varying3(std::array::from_fn(|k| &self.cl_v[k][..n]))
        } else {
            Arg::uniform3(self.cl_u)
        }
    }
}

/// Working storage for one program: its registers, plus splatted arguments.
#[derive(Default)]
pub struct Frame {
    regs: Vec<Vec<f32>>,
    splat: Vec<Vec<f32>>,
}

impl Frame {
    fn prepare(&mut self, lanes: usize) {
        if self.regs.len() < lanes {
            self.regs.resize_with(lanes, || vec![0.0; CHUNK]);
        }
    }
}

/// Is the operation element-wise (each output lane a function of the same lane of
/// its arguments at the same point)? Those take uniform arguments as they are.
fn elementwise(op: &Op) -> bool {
    matches!(
        op,
        Op::Neg
            | Op::Abs
            | Op::Sqrt
            | Op::Floor
            | Op::Ceil
            | Op::Sin
            | Op::Cos
            | Op::Exp
            | Op::Log
            | Op::Sign
            | Op::Add
            | Op::Sub
            | Op::Mul
            | Op::Div
            | Op::Min
            | Op::Max
            | Op::Pow
            | Op::Mod
            | Op::Step
            | Op::Less
            | Op::Mix
            | Op::Clamp
            | Op::Smoothstep
            | Op::Select
    )
}

/// An operand as an argument of the current chunk of `n` points.
#[inline]
fn resolve<'a>(
    prog: &Program,
    o: Operand,
    inputs: &Inputs<'a>,
    regs: &'a [Vec<f32>],
    n: usize,
) -> Arg<'a> {
    match o {
        Operand::Const(c) => match &prog.consts[c as usize] {
            Value::Float(x) => Arg::uniform1(*x),
            Value::Triple(_, v) => Arg::uniform3(*v),
            Value::Str(_) | Value::List(_) => Arg::ZERO,
        },
        Operand::Global(g) => {
            debug_assert!(inputs.get(g).is_some(), "global {g:?} not provided");
            inputs.get(g).unwrap_or(if g.lanes() == 3 {
                Arg::uniform3(Vec3::ZERO)
            } else {
                Arg::ZERO
            })
        }
        Operand::Reg(r) => {
            let base = prog.reg_base[r as usize] as usize;
            if prog.reg_lanes[r as usize] == 1 {
                Arg::varying1(&regs[base][..n])
            } else {
                Arg::varying3(std::array::from_fn(|k| &regs[base + k][..n]))
            }
        }
    }
}

/// The value of output `k` of `prog` after [`run`] (reading `frame`).
pub fn output<'a>(
    prog: &Program,
    k: usize,
    inputs: &Inputs<'a>,
    frame: &'a Frame,
    n: usize,
) -> Arg<'a> {
    resolve(prog, prog.outputs[k], inputs, &frame.regs, n)
}

/// Runs every instruction of `prog` over the chunk of `n` points (n ≤ [`CHUNK`]).
/// `lights` are the scene's lights as they reach this chunk (read by the
/// illumination operations only); `shadows` what shadow lookups read (light
/// shaders; none: nothing is in shadow).
pub fn run(
    prog: &Program,
    inputs: &Inputs,
    spaces: &Spaces,
    lights: &[LitLight],
    shadows: Option<&dyn ShadowSource>,
    n: usize,
    frame: &mut Frame,
) {
    debug_assert!(n <= CHUNK);
    frame.prepare(prog.total_lanes as usize);
    let ext = Ext {
        spaces,
        lights,
        shadows,
    };
    for ins in &prog.instrs {
        // Most operations take a few arguments: their argument array is small, so
        // that a short chunk does not pay for setting up the largest one.
        if prog.args(ins).len() <= FEW_ARGS {
            step::<FEW_ARGS>(prog, ins, inputs, &ext, n, frame);
        } else {
            step::<MAX_ARGS>(prog, ins, inputs, &ext, n, frame);
        }
    }
}

/// The argument count [`run`] sizes its common argument array for.
const FEW_ARGS: usize = 4;

/// Runs instruction `ins` (at most `N` arguments) over the chunk of `n` points.
fn step<const N: usize>(
    prog: &Program,
    ins: &super::program::Instr,
    inputs: &Inputs,
    ext: &Ext,
    n: usize,
    frame: &mut Frame,
) {
    let Frame { regs, splat } = frame;
    let w = prog.reg_lanes[ins.dst as usize] as usize;
    let base = prog.reg_base[ins.dst as usize] as usize;
    // SSA: the destination is never an argument, so it can be moved out while
    // the arguments borrow the other registers.
    let mut dst: [Vec<f32>; 3] = Default::default();
    for k in 0..w {
        dst[k] = std::mem::take(&mut regs[base + k]);
    }
    let ops = prog.args(ins);
    let splat_uniform = !elementwise(&ins.op);
    if splat_uniform {
        if splat.len() < 3 * ops.len() {
            splat.resize_with(3 * ops.len(), || vec![0.0; CHUNK]);
        }
        for (j, &o) in ops.iter().enumerate() {
            let a = resolve(prog, o, inputs, regs, n);
            for k in 0..a.width() {
                if let Lane::U(x) = a.lane(k) {
                    splat[3 * j + k][..n].fill(x);
                }
            }
        }
    }
    let mut args = [Arg::ZERO; N];
    for (j, &o) in ops.iter().enumerate() {
        let a = resolve(prog, o, inputs, regs, n);
        args[j] = if splat_uniform && !matches!(o, Operand::Reg(_)) {
            let lanes: [Lane; 3] = std::array::from_fn(|k| match a.lane(k) {
                Lane::U(_) => Lane::V(&splat[3 * j + k][..n]),
                v => v,
            });
            Arg {
                lanes,
                width: a.width,
            }
        } else {
            a
        };
    }
    {
        let mut d: [&mut [f32]; 3] = {
            let [a, b, c] = &mut dst;
            [&mut a[..], &mut b[..], &mut c[..]]
        };
        for dl in d.iter_mut().take(w) {
            let s = std::mem::take(dl);
            *dl = &mut s[..n];
        }
        exec(&ins.op, &args[..ops.len()], &mut d[..w], ext, n);
    }
    for k in 0..w {
        regs[base + k] = std::mem::take(&mut dst[k]);
    }
}

/// A value readable at point `i`: a uniform (one value) or a varying slice.
trait At: Copy {
    fn at(self, i: usize) -> f32;
    /// Hint for bounds-check elimination: the loop reads indices < n.
    fn check(self, n: usize);
}

impl At for f32 {
    #[inline(always)]
    fn at(self, _: usize) -> f32 {
        self
    }
    #[inline(always)]
    fn check(self, _: usize) {}
}

impl At for &[f32] {
    #[inline(always)]
    fn at(self, i: usize) -> f32 {
        self[i]
    }
    #[inline(always)]
    fn check(self, n: usize) {
        assert!(self.len() >= n);
    }
}

#[inline(always)]
fn run1<A: At>(d: &mut [f32], a: A, f: impl Fn(f32) -> f32) {
    let n = d.len();
    a.check(n);
    for i in 0..n {
        d[i] = f(a.at(i));
    }
}

#[inline(always)]
fn run2<A: At, B: At>(d: &mut [f32], a: A, b: B, f: impl Fn(f32, f32) -> f32) {
    let n = d.len();
    a.check(n);
    b.check(n);
    for i in 0..n {
        d[i] = f(a.at(i), b.at(i));
    }
}

#[inline(always)]
fn run3<A: At, B: At, C: At>(d: &mut [f32], a: A, b: B, c: C, f: impl Fn(f32, f32, f32) -> f32) {
    let n = d.len();
    a.check(n);
    b.check(n);
    c.check(n);
    for i in 0..n {
        d[i] = f(a.at(i), b.at(i), c.at(i));
    }
}

#[inline(always)]
fn map1(d: &mut [&mut [f32]], a: &Arg, f: impl Fn(f32) -> f32 + Copy) {
    for (k, dl) in d.iter_mut().enumerate() {
        match a.lane(k) {
            Lane::U(x) => dl.fill(f(x)),
            Lane::V(x) => run1(dl, x, f),
        }
    }
}

#[inline(always)]
fn map2(d: &mut [&mut [f32]], a: &Arg, b: &Arg, f: impl Fn(f32, f32) -> f32 + Copy) {
    use Lane::{U, V};
    for (k, dl) in d.iter_mut().enumerate() {
        match (a.lane(k), b.lane(k)) {
            (U(x), U(y)) => dl.fill(f(x, y)),
            (U(x), V(y)) => run2(dl, x, y, f),
            (V(x), U(y)) => run2(dl, x, y, f),
            (V(x), V(y)) => run2(dl, x, y, f),
        }
    }
}

#[inline(always)]
fn map3(d: &mut [&mut [f32]], a: &Arg, b: &Arg, c: &Arg, f: impl Fn(f32, f32, f32) -> f32 + Copy) {
    use Lane::{U, V};
    for (k, dl) in d.iter_mut().enumerate() {
        match (a.lane(k), b.lane(k), c.lane(k)) {
            (U(x), U(y), U(z)) => dl.fill(f(x, y, z)),
            (U(x), U(y), V(z)) => run3(dl, x, y, z, f),
            (U(x), V(y), U(z)) => run3(dl, x, y, z, f),
            (U(x), V(y), V(z)) => run3(dl, x, y, z, f),
            (V(x), U(y), U(z)) => run3(dl, x, y, z, f),
            (V(x), U(y), V(z)) => run3(dl, x, y, z, f),
            (V(x), V(y), U(z)) => run3(dl, x, y, z, f),
            (V(x), V(y), V(z)) => run3(dl, x, y, z, f),
        }
    }
}

// --- The safe scalar functions shared by the evaluator and constant folding.

#[inline(always)]
pub(crate) fn safe_div(a: f32, b: f32) -> f32 {
    if b == 0.0 {
        0.0
    } else {
        a / b
    }
}

#[inline(always)]
pub(crate) fn safe_mod(a: f32, b: f32) -> f32 {
    if b == 0.0 {
        0.0
    } else {
        a - b * (a / b).floor()
    }
}

#[inline(always)]
pub(crate) fn safe_pow(a: f32, b: f32) -> f32 {
    if a < 0.0 && b.fract() != 0.0 {
        0.0
    } else {
        a.powf(b)
    }
}

#[inline(always)]
pub(crate) fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    if e0 == e1 {
        return if x < e0 { 0.0 } else { 1.0 };
    }
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Catmull–Rom spline through `k` (≥ 4 knots) at t ∈ [0, 1] (RenderMan `spline`):
/// the curve runs from k[1] at t = 0 to k[n − 2] at t = 1.
pub(crate) fn catmull_rom(t: f32, k: &[f32]) -> f32 {
    let nseg = k.len() - 3;
    let x = t.clamp(0.0, 1.0) * nseg as f32;
    let seg = (x.floor() as usize).min(nseg - 1);
    let u = x - seg as f32;
    let (p0, p1, p2, p3) = (k[seg], k[seg + 1], k[seg + 2], k[seg + 3]);
    let (u2, u3) = (u * u, u * u * u);
    0.5 * ((-u3 + 2.0 * u2 - u) * p0
        + (3.0 * u3 - 5.0 * u2 + 2.0) * p1
        + (-3.0 * u3 + 4.0 * u2 + u) * p2
        + (u3 - u2) * p3)
}

/// What operations read besides their arguments.
struct Ext<'a> {
    spaces: &'a Spaces,
    lights: &'a [LitLight],
    shadows: Option<&'a dyn ShadowSource>,
}

/// Executes one operation: `d` are the destination lanes (chunk length each).
fn exec(op: &Op, a: &[Arg], d: &mut [&mut [f32]], ext: &Ext, n: usize) {
    let (spaces, lights) = (ext.spaces, ext.lights);
    match op {
        Op::Neg => map1(d, &a[0], |x| -x),
        Op::Abs => map1(d, &a[0], f32::abs),
        Op::Sqrt => map1(d, &a[0], |x| x.max(0.0).sqrt()),
        Op::Floor => map1(d, &a[0], f32::floor),
        Op::Ceil => map1(d, &a[0], f32::ceil),
        Op::Sin => map1(d, &a[0], f32::sin),
        Op::Cos => map1(d, &a[0], f32::cos),
        Op::Exp => map1(d, &a[0], f32::exp),
        Op::Log => map1(d, &a[0], |x| x.max(f32::MIN_POSITIVE).ln()),
        Op::Sign => map1(d, &a[0], |x| {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        }),
        Op::Add => map2(d, &a[0], &a[1], |x, y| x + y),
        Op::Sub => map2(d, &a[0], &a[1], |x, y| x - y),
        Op::Mul => map2(d, &a[0], &a[1], |x, y| x * y),
        Op::Div => map2(d, &a[0], &a[1], safe_div),
        Op::Min => map2(d, &a[0], &a[1], f32::min),
        Op::Max => map2(d, &a[0], &a[1], f32::max),
        Op::Pow => map2(d, &a[0], &a[1], safe_pow),
        Op::Mod => map2(d, &a[0], &a[1], safe_mod),
        Op::Step => map2(d, &a[0], &a[1], |e, x| if x < e { 0.0 } else { 1.0 }),
        Op::Less => map2(d, &a[0], &a[1], |x, y| if x < y { 1.0 } else { 0.0 }),
        Op::Mix => map3(d, &a[0], &a[1], &a[2], |x, y, t| x * (1.0 - t) + y * t),
        Op::Clamp => map3(d, &a[0], &a[1], &a[2], |x, lo, hi| x.max(lo).min(hi)),
        Op::Smoothstep => map3(d, &a[0], &a[1], &a[2], smoothstep),
        Op::Select => map3(
            d,
            &a[0],
            &a[1],
            &a[2],
            |c, x, y| if c > 0.0 { x } else { y },
        ),
        Op::Dot => {
            let (x, y) = (a[0].slices(), a[1].slices());
            for i in 0..n {
                d[0][i] = x[0][i] * y[0][i] + x[1][i] * y[1][i] + x[2][i] * y[2][i];
            }
        }
        Op::Length => {
            let x = a[0].slices();
            for i in 0..n {
                d[0][i] = (x[0][i] * x[0][i] + x[1][i] * x[1][i] + x[2][i] * x[2][i]).sqrt();
            }
        }
        Op::Cross => {
            let (x, y) = (a[0].slices(), a[1].slices());
            for i in 0..n {
                let c = Vec3::new(x[0][i], x[1][i], x[2][i])
                    .cross(Vec3::new(y[0][i], y[1][i], y[2][i]));
                (d[0][i], d[1][i], d[2][i]) = (c.x, c.y, c.z);
            }
        }
        Op::Normalize => {
            let x = a[0].slices();
            let [d0, d1, d2] = d else { unreachable!() };
            normalize_into([d0, d1, d2], x, n);
        }
        Op::Comp(c) => {
            let x = a[0].slices();
            d[0].copy_from_slice(&x[*c as usize][..n]);
        }
        Op::Make3 => {
            for k in 0..3 {
                d[k].copy_from_slice(&a[k].slice()[..n]);
            }
        }
        Op::FaceForward => {
            let (nn, ii, nr) = (a[0].slices(), a[1].slices(), a[2].slices());
            for i in 0..n {
                let s = if ii[0][i] * nr[0][i] + ii[1][i] * nr[1][i] + ii[2][i] * nr[2][i] > 0.0 {
                    -1.0
                } else {
                    1.0
                };
                for k in 0..3 {
                    d[k][i] = s * nn[k][i];
                }
            }
        }
        Op::Reflect => {
            let (ii, nn) = (a[0].slices(), a[1].slices());
            for i in 0..n {
                let dot = ii[0][i] * nn[0][i] + ii[1][i] * nn[1][i] + ii[2][i] * nn[2][i];
                for k in 0..3 {
                    d[k][i] = ii[k][i] - 2.0 * dot * nn[k][i];
                }
            }
        }
        Op::Refract => {
            let (ii, nn, eta) = (a[0].slices(), a[1].slices(), a[2].slice());
            for i in 0..n {
                let r = brdf::refract(ii_at(ii, i), ii_at(nn, i), eta[i]);
                (d[0][i], d[1][i], d[2][i]) = (r.x, r.y, r.z);
            }
        }
        Op::Transform { kind, from, to } => {
            let m = spaces.matrix(*from, *to);
            let x = a[0].slices();
            let m3 = match kind {
                XformKind::Normal => Mat3::from_mat4(m).inverse().transpose(),
                _ => Mat3::from_mat4(m),
            };
            let t = if *kind == XformKind::Point {
                m.w_axis.truncate()
            } else {
                Vec3::ZERO
            };
            for i in 0..n {
                let v = m3 * ii_at(x, i) + t;
                (d[0][i], d[1][i], d[2][i]) = (v.x, v.y, v.z);
            }
        }
        Op::Noise(lanes) => {
            let x = a[0].slices();
            if *lanes == 1 {
                for i in 0..n {
                    d[0][i] = noise::noise1(ii_at(x, i));
                }
            } else {
                for i in 0..n {
                    let v = noise::noise3(ii_at(x, i));
                    (d[0][i], d[1][i], d[2][i]) = (v.x, v.y, v.z);
                }
            }
        }
        Op::NoiseGrad => {
            let x = a[0].slices();
            for i in 0..n {
                let g = noise::noise1_grad(ii_at(x, i));
                (d[0][i], d[1][i], d[2][i]) = (g.x, g.y, g.z);
            }
        }
        Op::Turbulence(octaves) => {
            let x = a[0].slices();
            for i in 0..n {
                d[0][i] = noise::turbulence(ii_at(x, i), u32::from(*octaves));
            }
        }
        Op::Spline => {
            let t = a[0].slice();
            let knots = &a[1..];
            let mut k = [0f32; MAX_ARGS];
            for lane in 0..d.len() {
                for i in 0..n {
                    for (j, kn) in knots.iter().enumerate() {
                        k[j] = kn.slices()[lane][i];
                    }
                    d[lane][i] = catmull_rom(t[i], &k[..knots.len()]);
                }
            }
        }
        Op::Ambient => {
            for dl in d.iter_mut() {
                dl.fill(0.0);
            }
            for l in lights.iter().filter(|l| l.ambient && !l.off) {
                add_into(d, &l.cl(n));
            }
        }
        Op::Diffuse => brdf::diffuse(d, a[0].slices(), lights, n),
        Op::Specular => {
            let (nn, v) = (a[0].slices(), a[1].slices());
            let (r, s) = (a[2].slice(), a[3].slice());
            brdf::lobe(d, nn, v, lights, n, brdf::Lobe::Blinn, |i| {
                safe_div(s[i], r[i])
            });
        }
        Op::Blinn => {
            let (nn, v, e) = (a[0].slices(), a[1].slices(), a[2].slice());
            brdf::lobe(d, nn, v, lights, n, brdf::Lobe::Blinn, |i| e[i]);
        }
        Op::Phong => {
            let (nn, v, e) = (a[0].slices(), a[1].slices(), a[2].slice());
            brdf::lobe(d, nn, v, lights, n, brdf::Lobe::Phong, |i| e[i]);
        }
        Op::CookTorrance { lobes } => {
            let (nn, v) = (a[0].slices(), a[1].slices());
            let (ior, kappa) = (a[2].slice(), a[3].slice());
            let lobes: Vec<(&[f32], &[f32])> = (0..*lobes as usize)
                .map(|j| (a[4 + 2 * j].slice(), a[5 + 2 * j].slice()))
                .collect();
            brdf::cook_torrance(d, nn, v, ior, kappa, &lobes, lights, n);
        }
        Op::Texture(t) => t.eval(a, d, n),
        Op::Environment(e) => e.eval(a, d, n),
        Op::Shadow(s) => super::shadow::eval(s, a, d, n, ext.shadows),
        Op::Custom(k) => k.eval(a, d),
    }
}

/// The triple at point `i` of three lane slices.
#[inline(always)]
pub(crate) fn ii_at(x: [&[f32]; 3], i: usize) -> Vec3 {
    Vec3::new(x[0][i], x[1][i], x[2][i])
}

/// d += a, lane by lane (a uniform or varying).
fn add_into(d: &mut [&mut [f32]], a: &Arg) {
    for (k, dl) in d.iter_mut().enumerate() {
        match a.lane(k) {
            Lane::U(x) => dl.iter_mut().for_each(|o| *o += x),
            Lane::V(x) => dl.iter_mut().zip(x).for_each(|(o, x)| *o += x),
        }
    }
}

/// Unit vectors of `x` into `d` (zero stays zero).
pub(crate) fn normalize_into(d: [&mut [f32]; 3], x: [&[f32]; 3], n: usize) {
    let [d0, d1, d2] = d;
    let (x0, x1, x2) = (&x[0][..n], &x[1][..n], &x[2][..n]);
    let (d0, d1, d2) = (&mut d0[..n], &mut d1[..n], &mut d2[..n]);
    for i in 0..n {
        let l2 = x0[i] * x0[i] + x1[i] * x1[i] + x2[i] * x2[i];
        let inv = if l2 > 0.0 { 1.0 / l2.sqrt() } else { 0.0 };
        d0[i] = x0[i] * inv;
        d1[i] = x1[i] * inv;
        d2[i] = x2[i] * inv;
    }
}

/// Evaluates `op` on constant arguments (constant folding): runs the evaluator on a
/// one-point chunk. Returns the lanes of the result.
pub(crate) fn fold(op: &Op, args: &[Value], lanes: usize) -> Vec<f32> {
    let a: Vec<Arg> = args
        .iter()
        .map(|v| match v {
            Value::Float(x) => Arg::uniform1(*x),
            Value::Triple(_, t) => Arg::uniform3(*t),
            Value::Str(_) | Value::List(_) => Arg::ZERO,
        })
        .collect();
    // Non-element-wise operations read slices: give them one-point slices.
    let storage: Vec<[f32; 3]> = args
        .iter()
        .map(|v| match v {
            Value::Float(x) => [*x; 3],
            Value::Triple(_, t) => t.to_array(),
            Value::Str(_) | Value::List(_) => [0.0; 3],
        })
        .collect();
    let cols: Vec<[[f32; 1]; 3]> = storage.iter().map(|s| [[s[0]], [s[1]], [s[2]]]).collect();
    let args1: Vec<Arg> = if elementwise(op) {
        a
    } else {
        cols.iter()
            .zip(args)
            .map(|(c, v)| {
                if v.ty().lanes() == 1 {
                    Arg::varying1(&c[0])
                } else {
                    Arg::varying3([&c[0], &c[1], &c[2]])
                }
            })
            .collect()
    };
    let mut out = [[0f32; 1]; 3];
    {
        let [o0, o1, o2] = &mut out;
        let mut d: [&mut [f32]; 3] = [o0, o1, o2];
        let ext = Ext {
            spaces: &Spaces::default(),
            lights: &[],
            shadows: None,
        };
        exec(op, &args1, &mut d[..lanes], &ext, 1);
    }
    out[..lanes].iter().map(|o| o[0]).collect()
}
