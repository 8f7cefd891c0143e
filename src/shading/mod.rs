//! Shading: lights, materials and the one batch interface every hider calls.
//!
//! A hider hands over a [`ShadeBatch`] — the visible points of one material in
//! structure-of-arrays form (a run of samples or a grid of micropolygon vertices) —
//! and gets colours back. Batching by material keeps the inner loops branch-free over
//! plain arrays, which the compiler vectorises.
//!
//! The models are those of Foley et al. ch. 16: ambient plus Lambert diffuse
//! (Eq. 16.9) plus a Blinn–Phong highlight (Eq. 16.15–16.17, the halfway vector form
//! RenderMan's `specular()` uses), with light attenuation `f_att = min(1 / (c1 + c2·d + c3·d²), 1)`
//! (Eq. 16.8) and Warn spotlights (§16.1.6).

mod light;

pub use light::{Light, LightKind};

use glam::{Vec2, Vec3};

/// How a material computes colour.
#[derive(Clone, Debug, PartialEq)]
pub enum Shader {
    /// Emits `color` exactly, no lighting (RenderMan `constant`).
    Constant,
    /// `ka·ambient + kd·diffuse` (RenderMan `matte`).
    Matte,
    /// Matte plus a Blinn highlight of `specular_color` (RenderMan `plastic`).
    Plastic,
    /// Unlit procedural checkerboard in texture space: `color` where
    /// ⌊u·f⌋ + ⌊v·f⌋ is even, `color2` where odd (f = `checker_scale`).
    Checker,
}

impl Shader {
    /// Whether the shader reads texture coordinates (hiders may skip computing
    /// them otherwise).
    pub fn reads_uv(&self) -> bool {
        matches!(self, Shader::Checker)
    }
}

/// Where lighting is evaluated (Foley §16.2.4–16.2.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Normals interpolated, lighting at every shaded point.
    Phong,
    /// Lighting at the vertices, colours interpolated.
    Gouraud,
}

/// A surface material (the scene's `[[material]]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub shader: Shader,
    /// Surface colour Cs (linear RGB).
    pub color: Vec3,
    pub ka: f32,
    pub kd: f32,
    pub ks: f32,
    /// Blinn exponent; RenderMan's `roughness` r gives exponent 1/r.
    pub exponent: f32,
    pub specular_color: Vec3,
    /// Opacity in [0, 1] (RenderMan Os, grey); 1 = opaque. Only the Reyes hider
    /// composites partial opacity; the triangle hiders treat every surface as opaque.
    pub opacity: f32,
    /// Phong or Gouraud (scene key `shading`).
    pub interpolation: Interpolation,
    /// Checker frequency in texture space (`checker` shader).
    pub checker_scale: f32,
    /// Second checker colour.
    pub color2: Vec3,
}

impl Material {
    /// RenderMan's default surface: matte-like plastic in white.
    pub fn default_named(name: &str) -> Material {
        Material {
            name: name.to_string(),
            shader: Shader::Plastic,
            color: Vec3::ONE,
            ka: 1.0,
            kd: 0.5,
            ks: 0.5,
            exponent: 10.0,
            specular_color: Vec3::ONE,
            opacity: 1.0,
            interpolation: Interpolation::Phong,
            checker_scale: 8.0,
            color2: Vec3::ZERO,
        }
    }
}

/// The visible points to shade, structure-of-arrays, all in world space.
/// `n` are unit shading normals already turned to face the viewer.
#[derive(Clone, Debug, Default)]
pub struct ShadeBatch {
    pub p: Vec<Vec3>,
    pub n: Vec<Vec3>,
    pub uv: Vec<Vec2>,
}

impl ShadeBatch {
    pub fn clear(&mut self) {
        self.p.clear();
        self.n.clear();
        self.uv.clear();
    }

    pub fn len(&self) -> usize {
        self.p.len()
    }

    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
    }

    pub fn push(&mut self, p: Vec3, n: Vec3, uv: Vec2) {
        self.p.push(p);
        self.n.push(n);
        self.uv.push(uv);
    }
}

/// Everything the shaders read besides the batch: lights and the eye.
#[derive(Clone, Debug)]
pub struct ShadingContext<'a> {
    pub lights: &'a [Light],
    pub eye: Vec3,
}

/// Shades `batch` with `material`, writing one linear RGB colour per point to `out`.
///
/// One material per call; hiders group their points by material first.
pub fn shade(ctx: &ShadingContext, material: &Material, batch: &ShadeBatch, out: &mut [Vec3]) {
    let n = batch.len();
    assert_eq!(out.len(), n, "one output per shaded point");
    match material.shader {
        Shader::Constant => out.fill(material.color),
        Shader::Checker => {
            let f = material.checker_scale;
            for (o, uv) in out.iter_mut().zip(&batch.uv) {
                // Wrapping: only the parity matters, and huge (u, v) saturate.
                let k = ((uv.x * f).floor() as i64).wrapping_add((uv.y * f).floor() as i64);
                *o = if k & 1 == 0 {
                    material.color
                } else {
                    material.color2
                };
            }
        }
        Shader::Matte | Shader::Plastic => {
            let specular = material.shader == Shader::Plastic && material.ks > 0.0;
            let ambient: Vec3 = ctx
                .lights
                .iter()
                .filter(|l| matches!(l.kind, LightKind::Ambient))
                .fold(Vec3::ZERO, |a, l| a + l.radiance());
            let cs = material.color;
            let amb = cs * ambient * material.ka;
            // Point by point, lights in scene order: no per-batch temporaries (their
            // allocation cost page faults on every tile).
            for i in 0..n {
                let (p, nn) = (batch.p[i], batch.n[i]);
                let view = if specular {
                    (ctx.eye - p).normalize_or_zero()
                } else {
                    Vec3::ZERO
                };
                let (mut diffuse, mut spec) = (Vec3::ZERO, Vec3::ZERO);
                for light in ctx.lights {
                    if let LightKind::Ambient = light.kind {
                        continue;
                    }
                    let (l, cl) = light.illuminate(p);
                    let nl = nn.dot(l);
                    if nl <= 0.0 {
                        continue;
                    }
                    diffuse += cl * nl;
                    if specular {
                        let h = (l + view).normalize_or_zero();
                        let nh = nn.dot(h).max(0.0);
                        spec += cl * nh.powf(material.exponent);
                    }
                }
                out[i] = amb + cs * diffuse * material.kd;
                if specular {
                    out[i] += material.specular_color * spec * material.ks;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch1(p: Vec3, n: Vec3) -> ShadeBatch {
        let mut b = ShadeBatch::default();
        b.push(p, n, Vec2::ZERO);
        b
    }

    #[test]
    fn constant_emits_its_colour_exactly() {
        let m = Material {
            shader: Shader::Constant,
            color: Vec3::new(1.0, 0.25, 0.0),
            ..Material::default_named("c")
        };
        let lights = [Light::distant(Vec3::new(0.0, 0.0, -1.0), Vec3::ONE, 3.0)];
        let ctx = ShadingContext {
            lights: &lights,
            eye: Vec3::Z,
        };
        let mut out = [Vec3::ZERO];
        shade(&ctx, &m, &batch1(Vec3::ZERO, Vec3::Z), &mut out);
        assert_eq!(out[0], Vec3::new(1.0, 0.25, 0.0));
    }

    #[test]
    fn lambert_follows_cosine_law() {
        let m = Material {
            shader: Shader::Matte,
            kd: 1.0,
            ka: 0.0,
            ..Material::default_named("m")
        };
        // Light travelling along -z hits a +z-facing surface head-on, then at 60°.
        let lights = [Light::distant(Vec3::new(0.0, 0.0, -1.0), Vec3::ONE, 1.0)];
        let ctx = ShadingContext {
            lights: &lights,
            eye: Vec3::Z,
        };
        let mut out = [Vec3::ZERO];
        shade(&ctx, &m, &batch1(Vec3::ZERO, Vec3::Z), &mut out);
        assert!((out[0].x - 1.0).abs() < 1e-6);
        let n = Vec3::new(60f32.to_radians().sin(), 0.0, 60f32.to_radians().cos());
        shade(&ctx, &m, &batch1(Vec3::ZERO, n), &mut out);
        assert!((out[0].x - 0.5).abs() < 1e-6, "{}", out[0].x);
    }

    #[test]
    fn blinn_highlight_peaks_at_mirror_direction() {
        let m = Material {
            shader: Shader::Plastic,
            kd: 0.0,
            ka: 0.0,
            ks: 1.0,
            exponent: 50.0,
            ..Material::default_named("p")
        };
        let lights = [Light::distant(Vec3::new(0.0, 0.0, -1.0), Vec3::ONE, 1.0)];
        let ctx = ShadingContext {
            lights: &lights,
            eye: Vec3::new(0.0, 0.0, 10.0),
        };
        let mut out = [Vec3::ZERO];
        shade(&ctx, &m, &batch1(Vec3::ZERO, Vec3::Z), &mut out);
        assert!((out[0].x - 1.0).abs() < 1e-5);
        let tilted = Vec3::new(0.3, 0.0, 1.0).normalize();
        shade(&ctx, &m, &batch1(Vec3::ZERO, tilted), &mut out);
        assert!(out[0].x < 0.5);
    }
}
