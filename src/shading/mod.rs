//! Shading: pluggable shade trees compiled to batch programs, and the one batch
//! interface every hider calls.
//!
//! ```text
//!  graph (TOML: shaders/*.toml, a user's file, or inline in the scene)
//!    │ graph     parse: nodes, inputs, parameters, output node (file:line kept)
//!    │ compile   type check, cycles, lowering with constant folding, common
//!    │           subexpressions and algebraic identities, derivatives, dead code
//!    ▼
//!  Program ── a flat instruction stream over SSA registers (program)
//!    │
//!  hider ─▶ ShadingBatch (batch: SoA, only the globals the programs read)
//!    │ shade     per chunk of ≤ 256 points: lights that reach the chunk (lights),
//!    │           the surface program (eval), then the atmosphere
//!    ▼
//!  Ci, Oi per point (premultiplied, as RenderMan's)
//! ```
//!
//! Cook's shade trees (SIGGRAPH 1984; Foley §16.14.3): every surface, light,
//! displacement and atmosphere is a graph of nodes (`nodes`: arithmetic, vectors,
//! noise, the illumination models of Foley ch. 16 in `brdf`, derivatives), compiled
//! once at load into a program that runs over whole batches in structure-of-arrays
//! form — one pass per instruction, no per-point recursion, dispatch or allocation
//! (the OSL / Cycles SVM design). Node types can be added from Rust (`registry`).
//! The materials and lights users know by name (RenderMan's `plastic`, `matte`,
//! `spotlight`…) are graph files of the shipped `library`. See `docs/shading.md`.

pub mod batch;
pub mod brdf;
pub mod compile;
pub mod eval;
pub mod graph;
pub mod library;
pub mod lights;
pub mod nodes;
pub mod noise;
pub mod program;
pub mod registry;
pub mod shadow;
pub mod texture;
pub mod types;

use std::path::Path;
use std::sync::Arc;

use glam::{Mat4, Vec3};

pub use batch::ShadingBatch;
pub use compile::Override;
pub use graph::{Input, Loc};
pub use lights::Light;
pub use program::{Global, Needs, Program};
pub use registry::{NodeKernel, NodeRegistry, PortSpec};
pub use types::{ShaderKind, ShaderType, Value};

use crate::error::{Error, Result};
use eval::{Arg, Frame, Inputs, Spaces, CHUNK};
use lights::LightScratch;

/// The exponent of the `specular` node is `roughness_scale / roughness`. The
/// RenderMan Interface 3.2 writes 1/roughness; Aqsis, BMRT (and the shaders written
/// for them) use 8/roughness, which we follow so that RIB scenes look as they do
/// there. Set `roughness_scale = 1` on a specular node for the specification's.
pub const SPECULAR_SCALE: f32 = 8.0;

/// Where lighting is evaluated (Foley §16.2.4–16.2.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Normals interpolated, lighting at every shaded point.
    Phong,
    /// Lighting at the vertices, colours interpolated.
    Gouraud,
}

/// A surface material: its compiled shaders and the attributes that go with them.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    pub surface: Arc<Program>,
    /// Moves the surface before it is sampled (Reyes), or bends its normal only
    /// (the other hiders; see `docs/shading.md`).
    pub displacement: Option<Arc<Program>>,
    /// How far displacement may move a point (RenderMan `displacementbound`), in
    /// world units: grows the bound used for culling and bucketing.
    pub displacement_bound: f32,
    /// Surface colour Cs and opacity Os (linear RGB).
    pub color: Vec3,
    pub opacity: Vec3,
    pub interpolation: Interpolation,
}

/// A parameter value given in code.
pub fn param(name: &str, v: impl Into<Input>) -> (String, Input) {
    (name.to_string(), v.into())
}

impl From<f32> for Input {
    fn from(x: f32) -> Input {
        Input::Num(f64::from(x))
    }
}

impl From<Vec3> for Input {
    fn from(v: Vec3) -> Input {
        Input::List(
            v.to_array()
                .iter()
                .map(|&x| Input::Num(f64::from(x)))
                .collect(),
        )
    }
}

impl From<&str> for Input {
    fn from(s: &str) -> Input {
        Input::Str(s.to_string())
    }
}

/// Compiles library shader `shader` (or a `.toml` file, relative to `dir`) with the
/// parameter values `params`, as `label` in statistics.
pub fn instantiate(
    shader: &str,
    dir: &Path,
    params: &[(String, Input)],
    registry: &NodeRegistry,
    label: &str,
) -> Result<Program> {
    let g = library::load(shader, dir)?;
    let loc = Loc {
        file: Arc::from(Path::new("<code>")),
        line: 1,
    };
    let ov: Vec<Override> = params
        .iter()
        .map(|(n, v)| Override {
            name: n.clone(),
            value: v.clone(),
            loc: loc.clone(),
        })
        .collect();
    let mut p = compile::compile(&g, &ov, registry)?;
    p.name = label.to_string();
    Ok(p)
}

impl Material {
    /// A material from a library shader (`"plastic"`, `"matte"`, …) with parameter
    /// values, for scenes built in code.
    pub fn from_library(name: &str, shader: &str, params: &[(String, Input)]) -> Result<Material> {
        let p = instantiate(
            shader,
            Path::new("."),
            params,
            &NodeRegistry::default(),
            &format!("{name} ({shader})"),
        )?;
        if p.kind != ShaderKind::Surface {
            return Err(Error::Usage(format!(
                "shader \"{shader}\" is not a surface shader"
            )));
        }
        Ok(Material {
            name: name.to_string(),
            surface: Arc::new(p),
            displacement: None,
            displacement_bound: 0.0,
            color: Vec3::ONE,
            opacity: Vec3::ONE,
            interpolation: Interpolation::Phong,
        })
    }

    /// The scene's default surface (objects without a material): white plastic
    /// with the library defaults.
    pub fn default_named(name: &str) -> Material {
        Material::from_library(name, "plastic", &[]).expect("the library's plastic compiles")
    }

    pub fn with_color(mut self, c: Vec3) -> Material {
        self.color = c;
        self
    }

    pub fn with_opacity(mut self, o: f32) -> Material {
        self.opacity = Vec3::splat(o);
        self
    }

    /// Whether the material's shaders read "object" space.
    pub fn object_space(&self) -> bool {
        self.surface.object_space || self.displacement.as_ref().is_some_and(|d| d.object_space)
    }

    /// Whether every point is opaque whatever the batch (Oi is the constant 1, or
    /// Os and Oi = Os).
    pub fn opaque(&self) -> bool {
        match self.surface.outputs[1] {
            program::Operand::Const(c) => match &self.surface.consts[c as usize] {
                Value::Triple(_, v) => v.min_element() >= 1.0,
                Value::Float(x) => *x >= 1.0,
                _ => false,
            },
            program::Operand::Global(Global::Os) => self.opacity.min_element() >= 1.0,
            _ => false,
        }
    }
}

impl Light {
    /// A light from a library light shader (`"distant"`, `"spotlight"`, …).
    pub fn from_library(name: &str, shader: &str, params: &[(String, Input)]) -> Result<Light> {
        let p = instantiate(
            shader,
            Path::new("."),
            params,
            &NodeRegistry::default(),
            &format!("{name} ({shader})"),
        )?;
        if p.kind != ShaderKind::Light {
            return Err(Error::Usage(format!(
                "shader \"{shader}\" is not a light shader"
            )));
        }
        Ok(Light {
            name: name.to_string(),
            program: Arc::new(p),
        })
    }

    fn library(shader: &str, params: &[(String, Input)]) -> Light {
        Light::from_library(shader, shader, params).expect("library lights compile")
    }

    pub fn ambient(color: Vec3, intensity: f32) -> Light {
        Light::library(
            "ambient",
            &[param("color", color), param("intensity", intensity)],
        )
    }

    /// Parallel light travelling along `direction`.
    pub fn distant(direction: Vec3, color: Vec3, intensity: f32) -> Light {
        Light::library(
            "distant",
            &[
                param("direction", direction),
                param("color", color),
                param("intensity", intensity),
            ],
        )
    }

    /// A point light with Foley's attenuation coefficients `c` (Eq. 16.8).
    pub fn point(position: Vec3, color: Vec3, intensity: f32, c: [f32; 3]) -> Light {
        Light::library(
            "point",
            &[
                param("position", position),
                param("color", color),
                param("intensity", intensity),
                param("c1", c[0]),
                param("c2", c[1]),
                param("c3", c[2]),
            ],
        )
    }
}

/// Everything shading reads besides the batch: the lights, the atmosphere and the
/// camera.
#[derive(Clone, Copy)]
pub struct ShadingContext<'a> {
    pub lights: &'a [Light],
    pub atmosphere: Option<&'a Program>,
    pub eye: Vec3,
    /// The world point the batch's P is measured from (`Scene::origin`; zero for
    /// scenes near the world origin). P reaches the shaders in world space, P +
    /// origin; I is formed from the batch's own P and `eye − origin`, so that far
    /// from the world origin the view vector keeps the precision of the offsets.
    pub origin: Vec3,
    /// World → RenderMan camera space (left-handed: x right, y up, z forward).
    pub world_to_camera: Mat4,
    /// Apply displacement shaders as bump mapping only (hiders that cannot move
    /// the surface): the displaced normal replaces N, P stays.
    pub bump_displacement: bool,
    /// The shadow maps and ray casting that lights' shadow lookups read (none:
    /// nothing is in shadow).
    pub shadows: Option<&'a dyn shadow::ShadowSource>,
}

impl<'a> ShadingContext<'a> {
    /// The globals a batch of `mat` must provide.
    pub fn needs(&self, mat: &Material) -> Needs {
        let mut n = mat.surface.needs;
        if let Some(d) = &mat.displacement {
            n = n.union(d.needs);
        }
        if let Some(a) = self.atmosphere {
            n = n.union(a.needs);
        }
        // I is derived from P, the lights are evaluated at P; a degenerate normal
        // falls back to the geometric one.
        let lit = mat.surface.uses_lights || self.atmosphere.is_some_and(|a| a.uses_lights);
        if n.has(Global::I) || lit {
            n = n.with(Global::P);
        }
        // Shadow-map lookups filter over P's footprint.
        if lit {
            for l in self.lights {
                for g in [Global::DxP, Global::DyP] {
                    if l.program.needs.has(g) {
                        n = n.with(g);
                    }
                }
            }
        }
        if n.has(Global::N) {
            n = n.with(Global::Ng);
        }
        n
    }
}

/// Colour and opacity per shaded point.
#[derive(Clone, Debug, Default)]
pub struct ShadeOut {
    /// Premultiplied colour.
    pub ci: Vec<Vec3>,
    pub oi: Vec<Vec3>,
}

/// Per-thread working storage of [`shade`] and [`displace`], kept between calls.
#[derive(Default)]
pub struct ShadeScratch {
    surface: Frame,
    displacement: Frame,
    atmosphere: Frame,
    lights: LightScratch,
    /// I = P − E, world P (for a scene stored relative to an origin), the bumped
    /// normal, and the surface's Ci/Oi for the atmosphere.
    i: [Vec<f32>; 3],
    p_world: [Vec<f32>; 3],
    bump_n: [Vec<f32>; 3],
    ci: [Vec<f32>; 3],
    oi: [Vec<f32>; 3],
}

/// Counts of shading work, per program (`--stats`).
#[derive(Clone, Debug, Default)]
pub struct ShadingStats {
    pub shaders: Vec<ShaderCount>,
    pub lights: Vec<LightCount>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShaderCount {
    pub name: String,
    pub kind: Option<ShaderKind>,
    /// Chunks run, points shaded, and instructions executed (per chunk: each
    /// instruction runs once over the chunk's points).
    pub chunks: u64,
    pub points: u64,
    pub instructions: u64,
    /// Instruction × point pairs.
    pub point_instructions: u64,
    pub compile: program::CompileStats,
}

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LightCount {
    pub name: String,
    /// Chunks the light was evaluated for, and skipped for (it could not reach them).
    pub evaluated: u64,
    pub skipped: u64,
}

impl ShadingStats {
    fn shader(&mut self, p: &Program, points: usize) {
        // Programs are counted in the order they first run, so the last one
        // counted is the likeliest match.
        let last = self.shaders.len().checked_sub(1);
        let i = match last
            .filter(|&i| self.shaders[i].name == p.name)
            .or_else(|| self.shaders.iter().position(|s| s.name == p.name))
        {
            Some(i) => i,
            None => {
                self.shaders.push(ShaderCount {
                    name: p.name.clone(),
                    kind: Some(p.kind),
                    compile: p.stats,
                    ..Default::default()
                });
                self.shaders.len() - 1
            }
        };
        let s = &mut self.shaders[i];
        s.chunks += 1;
        s.points += points as u64;
        s.instructions += p.instrs.len() as u64;
        s.point_instructions += (p.instrs.len() * points) as u64;
    }

    /// Counts light `l`, the scene's light `k` (its entry is the k-th unless
    /// statistics of several scenes were merged).
    pub(crate) fn light(&mut self, k: usize, l: &Light, evaluated: bool) {
        let i = match self
            .lights
            .get(k)
            .filter(|s| s.name == l.program.name)
            .map(|_| k)
            .or_else(|| self.lights.iter().position(|s| s.name == l.program.name))
        {
            Some(i) => i,
            None => {
                self.lights.push(LightCount {
                    name: l.program.name.clone(),
                    ..Default::default()
                });
                self.lights.len() - 1
            }
        };
        if evaluated {
            self.lights[i].evaluated += 1;
        } else {
            self.lights[i].skipped += 1;
        }
    }

    pub fn merge(&mut self, o: &ShadingStats) {
        for s in &o.shaders {
            match self.shaders.iter_mut().find(|x| x.name == s.name) {
                Some(x) => {
                    x.chunks += s.chunks;
                    x.points += s.points;
                    x.instructions += s.instructions;
                    x.point_instructions += s.point_instructions;
                }
                None => self.shaders.push(s.clone()),
            }
        }
        for l in &o.lights {
            match self.lights.iter_mut().find(|x| x.name == l.name) {
                Some(x) => {
                    x.evaluated += l.evaluated;
                    x.skipped += l.skipped;
                }
                None => self.lights.push(l.clone()),
            }
        }
    }

    /// Light evaluations (light × chunk) over all lights.
    pub fn lights_evaluated(&self) -> u64 {
        self.lights.iter().map(|l| l.evaluated).sum()
    }

    pub fn lights_skipped(&self) -> u64 {
        self.lights.iter().map(|l| l.skipped).sum()
    }
}

/// The resolved inputs of one chunk: the batch's globals, plus E, Cs, Os and I.
fn chunk_inputs<'a>(
    ctx: &ShadingContext,
    mat: &Material,
    batch: &'a ShadingBatch,
    r: std::ops::Range<usize>,
    i_lanes: &'a mut [Vec<f32>; 3],
    p_lanes: &'a mut [Vec<f32>; 3],
    needs_i: bool,
) -> Inputs<'a> {
    let mut inputs = Inputs::default();
    for &g in batch::HIDER_GLOBALS {
        if let Some(a) = batch.arg(g, r.clone()) {
            inputs.set(g, a);
        }
    }
    inputs.set(Global::E, Arg::uniform3(ctx.eye));
    inputs.set(
        Global::Cs,
        batch
            .arg(Global::Cs, r.clone())
            .unwrap_or(Arg::uniform3(mat.color)),
    );
    inputs.set(
        Global::Os,
        batch
            .arg(Global::Os, r.clone())
            .unwrap_or(Arg::uniform3(mat.opacity)),
    );
    let n = r.len();
    if needs_i {
        if let Some(p) = inputs.get(Global::P) {
            let eye = ctx.eye - ctx.origin;
            for (k, lane) in i_lanes.iter_mut().enumerate() {
                lane.resize(CHUNK, 0.0);
                let e = eye[k];
                for j in 0..n {
                    lane[j] = p.at(k, j) - e;
                }
            }
            let i_lanes: &'a [Vec<f32>; 3] = i_lanes;
            inputs.set(
                Global::I,
                Arg::varying3(std::array::from_fn(|k| &i_lanes[k][..n])),
            );
        }
    }
    if ctx.origin != Vec3::ZERO {
        if let Some(p) = inputs.get(Global::P) {
            for (k, lane) in p_lanes.iter_mut().enumerate() {
                lane.resize(CHUNK, 0.0);
                let o = ctx.origin[k];
                for j in 0..n {
                    lane[j] = p.at(k, j) + o;
                }
            }
            let p_lanes: &'a [Vec<f32>; 3] = p_lanes;
            inputs.set(
                Global::P,
                Arg::varying3(std::array::from_fn(|k| &p_lanes[k][..n])),
            );
        }
    }
    inputs
}

/// The coordinate systems of `batch`, if a program that shades it (`progs`, and
/// the lights) transforms between spaces; the identities otherwise, which no
/// program reads (the inverses are not free on small batches).
fn spaces<'p>(
    ctx: &ShadingContext,
    batch: &ShadingBatch,
    progs: impl IntoIterator<Item = &'p Program>,
) -> Spaces {
    let lit = ctx.lights.iter().any(|l| l.program.transforms);
    if !lit && !progs.into_iter().any(|p| p.transforms) {
        return Spaces::default();
    }
    Spaces {
        world_to_camera: ctx.world_to_camera,
        camera_to_world: ctx.world_to_camera.inverse(),
        world_to_object: batch.object_to_world.inverse(),
        object_to_world: batch.object_to_world,
    }
}

/// A finite value or 0 (no NaN or infinity leaves a shader).
#[inline]
fn finite(v: Vec3) -> Vec3 {
    Vec3::select(v.is_finite_mask(), v, Vec3::ZERO)
}

/// Shades `batch` with `mat`: the surface program (after the displacement as bump,
/// if the context asks), then the atmosphere. Writes one premultiplied colour and
/// opacity per point into `out`.
pub fn shade(
    ctx: &ShadingContext,
    mat: &Material,
    batch: &ShadingBatch,
    out: &mut ShadeOut,
    sc: &mut ShadeScratch,
    stats: &mut ShadingStats,
) {
    let n = batch.len();
    out.ci.resize(n, Vec3::ZERO);
    out.oi.resize(n, Vec3::ZERO);
    let surf = &*mat.surface;
    let bump = mat
        .displacement
        .as_deref()
        .filter(|_| ctx.bump_displacement);
    let needs_i = ctx.needs(mat).has(Global::I);
    let sp = spaces(
        ctx,
        batch,
        [Some(surf), bump, ctx.atmosphere].into_iter().flatten(),
    );
    let ShadeScratch {
        surface,
        displacement,
        atmosphere,
        lights,
        i,
        p_world,
        bump_n,
        ci,
        oi,
    } = sc;
    for start in (0..n).step_by(CHUNK) {
        let end = (start + CHUNK).min(n);
        let m = end - start;
        let mut inputs = chunk_inputs(ctx, mat, batch, start..end, i, p_world, needs_i);
        if let Some(d) = bump {
            eval::run(d, &inputs, &sp, &[], None, m, displacement);
            stats.shader(d, m);
            let nn = eval::output(d, 1, &inputs, displacement, m);
            for lane in bump_n.iter_mut() {
                lane.resize(CHUNK, 0.0);
            }
            for j in 0..m {
                let v = finite(nn.vec3(j)).normalize_or_zero();
                (bump_n[0][j], bump_n[1][j], bump_n[2][j]) = (v.x, v.y, v.z);
            }
            let bn: &[Vec<f32>; 3] = bump_n;
            inputs.set(
                Global::N,
                Arg::varying3(std::array::from_fn(|k| &bn[k][..m])),
            );
        }
        let lit: &[eval::LitLight] = if surf.uses_lights {
            lights::evaluate(
                ctx.lights,
                &inputs,
                m,
                ctx.eye,
                &sp,
                ctx.shadows,
                lights,
                stats,
            );
            &lights.lit[..ctx.lights.len()]
        } else {
            &[]
        };
        eval::run(surf, &inputs, &sp, lit, None, m, surface);
        stats.shader(surf, m);
        let (c, o) = (
            eval::output(surf, 0, &inputs, surface, m),
            eval::output(surf, 1, &inputs, surface, m),
        );
        for j in 0..m {
            out.ci[start + j] = finite(c.vec3(j));
            out.oi[start + j] = finite(o.vec3(j)).clamp(Vec3::ZERO, Vec3::ONE);
        }
        if let Some(atm) = ctx.atmosphere {
            for k in 0..3 {
                ci[k].resize(CHUNK, 0.0);
                oi[k].resize(CHUNK, 0.0);
                for j in 0..m {
                    ci[k][j] = out.ci[start + j][k];
                    oi[k][j] = out.oi[start + j][k];
                }
            }
            inputs.set(
                Global::Ci,
                Arg::varying3(std::array::from_fn(|k| &ci[k][..m])),
            );
            inputs.set(
                Global::Oi,
                Arg::varying3(std::array::from_fn(|k| &oi[k][..m])),
            );
            let lit: &[eval::LitLight] = if atm.uses_lights {
                lights::evaluate(
                    ctx.lights,
                    &inputs,
                    m,
                    ctx.eye,
                    &sp,
                    ctx.shadows,
                    lights,
                    stats,
                );
                &lights.lit[..ctx.lights.len()]
            } else {
                &[]
            };
            eval::run(atm, &inputs, &sp, lit, None, m, atmosphere);
            stats.shader(atm, m);
            let (c, o) = (
                eval::output(atm, 0, &inputs, atmosphere, m),
                eval::output(atm, 1, &inputs, atmosphere, m),
            );
            for j in 0..m {
                out.ci[start + j] = finite(c.vec3(j));
                out.oi[start + j] = finite(o.vec3(j)).clamp(Vec3::ZERO, Vec3::ONE);
            }
        }
    }
}

/// Runs `mat`'s displacement shader over `batch`, writing the moved positions and
/// their normals (as the shader computes them; unit length) into `p` and `n`. A
/// material without one leaves the batch's P and N.
pub fn displace(
    ctx: &ShadingContext,
    mat: &Material,
    batch: &ShadingBatch,
    p: &mut Vec<Vec3>,
    nrm: &mut Vec<Vec3>,
    sc: &mut ShadeScratch,
    stats: &mut ShadingStats,
) {
    let n = batch.len();
    p.resize(n, Vec3::ZERO);
    nrm.resize(n, Vec3::ZERO);
    let Some(d) = mat.displacement.as_deref() else {
        for j in 0..n {
            p[j] = batch.get(Global::P, j);
            nrm[j] = batch.get(Global::N, j);
        }
        return;
    };
    let needs_i = d.needs.has(Global::I);
    let sp = spaces(ctx, batch, [d]);
    for start in (0..n).step_by(CHUNK) {
        let end = (start + CHUNK).min(n);
        let m = end - start;
        let inputs = chunk_inputs(
            ctx,
            mat,
            batch,
            start..end,
            &mut sc.i,
            &mut sc.p_world,
            needs_i,
        );
        eval::run(d, &inputs, &sp, &[], None, m, &mut sc.displacement);
        stats.shader(d, m);
        let (po, no) = (
            eval::output(d, 0, &inputs, &sc.displacement, m),
            eval::output(d, 1, &inputs, &sc.displacement, m),
        );
        for j in 0..m {
            // The shader moved world P; the batch (and the hider) hold P − origin.
            let q = po.vec3(j) - ctx.origin;
            p[start + j] = if q.is_finite() {
                q
            } else {
                batch.get(Global::P, start + j)
            };
            let nn = finite(no.vec3(j)).normalize_or_zero();
            nrm[start + j] = if nn == Vec3::ZERO {
                batch.get(Global::N, start + j)
            } else {
                nn
            };
        }
    }
}
