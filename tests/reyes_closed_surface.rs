//! Reyes acceptance 1: a camera inside a closed surface of bicubic patches sees no
//! background anywhere (no cracks between patches diced at different rates, nothing
//! lost at the eye plane), over many random views at 16 samples per pixel. The same
//! for a closed triangle mesh whose quads are partly diced as bilinear patches
//! (paired triangles) next to lone triangles — and (surface detail, acceptance 4)
//! for both displaced by noise along their normals: displaced vertices shared by
//! grids diced at different rates must still coincide bit for bit.

mod common;

use glam::Vec3;
use scanrender::camera::Camera;
use scanrender::geometry::mesh::TriangleMesh;
use scanrender::geometry::sphere::cube_sphere;
use scanrender::scene::{HiderKind, ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::Material;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.next(), self.next(), self.next()) * 2.0 - 1.0;
            if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// A cube of side 2 whose faces are 2k×2k quads with jittered lattice points (moved
/// within the face, so every quad is planar and convex but no parallelogram).
/// Two thirds of the quads are written as consecutive fan pairs (a, b, c), (a, c, d),
/// which the Reyes hider dices as one bilinear patch each; the rest have their
/// triangles written apart (and split along the other diagonal), so they stay lone
/// triangles next to the quads. Shared lattice points share one vertex index.
fn quad_box(k: i64, rng: &mut Rng) -> TriangleMesh {
    let mut index = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut vertex = |q: [i64; 3], rng: &mut Rng| -> u32 {
        *index.entry(q).or_insert_with(|| {
            // Interior lattice coordinates move within the face; ±k stay put.
            let mut p = Vec3::ZERO;
            for a in 0..3 {
                let c = q[a];
                let j = if c.abs() == k {
                    0.0
                } else {
                    (rng.next() - 0.5) * 0.6
                };
                p[a] = (c as f32 + j) / k as f32;
            }
            positions.push(p);
            positions.len() as u32 - 1
        })
    };
    let mut pairs = Vec::new();
    let mut lone = Vec::new();
    for f in 0..6 {
        let (axis, sign) = (f / 2, if f % 2 == 0 { 1 } else { -1 });
        let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
        for v in -k..k {
            for u in -k..k {
                let pt = |du: i64, dv: i64| {
                    let mut q = [0; 3];
                    q[axis] = sign * k;
                    q[ua] = u + du;
                    q[va] = v + dv;
                    q
                };
                let mut c = [pt(0, 0), pt(1, 0), pt(1, 1), pt(0, 1)].map(|q| vertex(q, rng));
                if sign < 0 {
                    c.reverse();
                }
                let [a, b, cc, d] = c;
                if (u + v + f as i64).rem_euclid(3) == 0 {
                    lone.push([a, b, d]);
                    lone.push([b, cc, d]);
                } else {
                    pairs.push([a, b, cc]);
                    pairs.push([a, cc, d]);
                }
            }
        }
    }
    // Lone triangles in between the pairs, never next to their partner.
    let mut indices = Vec::new();
    for (i, pair) in pairs.chunks(2).enumerate() {
        indices.extend_from_slice(pair);
        if let Some(&t) = lone.get(i) {
            indices.push(t);
        }
    }
    indices.extend(lone.iter().skip(pairs.len() / 2));
    TriangleMesh {
        positions,
        normals: None,
        uvs: None,
        indices,
        colors: None,
        opacities: None,
    }
}

/// What the views saw, summed.
#[derive(Default)]
struct Seen {
    displaced: u64,
    beyond_bound: u64,
}

/// Renders `views` random views from inside the unit ball (at `eye` = (r0, r1) of
/// the way to the wall, looking anywhere) of the closed surface `shape(view, rng)` in
/// `material` and asserts that no pixel sees the background.
fn no_background_from_inside(
    views: u64,
    (r0, r1): (f32, f32),
    material: &Material,
    shape: impl Fn(u64, &mut Rng) -> Shape,
) -> Seen {
    let magenta = Vec3::new(1.0, 0.0, 1.0);
    let mut rng = Rng(12345);
    let mut seen = Seen::default();
    for view in 0..views {
        // Near a wall (the k = 1 surface is at ≥ 0.8 of the way to the control
        // points), looking anywhere (often at the wall).
        let eye = rng.dir() * (r0 + (r1 - r0) * rng.next());
        let look = if view % 2 == 0 {
            eye * 2.0
        } else {
            eye + rng.dir()
        };
        let mut up = rng.dir();
        if up.cross(look - eye).length() < 0.1 {
            up = Vec3::Y;
        }
        let scene = Scene {
            image: ImageSettings {
                width: 96,
                height: 72,
                samples: 16,
                background: magenta,
                seed: view,
                ..ImageSettings::default()
            },
            render: RenderSettings {
                hider: HiderKind::Reyes,
                shading_rate: [1.0, 4.0, 0.5, 16.0, 0.25][view as usize % 5],
                ..RenderSettings::default()
            },
            origin: glam::DVec3::ZERO,
            camera: Camera {
                eye,
                look_at: look,
                up,
                fov_y: 20.0 + 60.0 * rng.next(),
                near: 0.01,
                far: 100.0,
                view: None,
            },
            lights: vec![],
            atmosphere: None,
            materials: vec![material.clone()],
            objects: vec![Object {
                name: "closed".into(),
                shape: shape(view, &mut rng),
                material: 0,
                two_sided: true,
                shading_rate: None,
                transform: glam::Mat4::IDENTITY,
                parametric: Default::default(),
            }],
            ..Default::default()
        };
        let mut sink = MemorySink::default();
        let stats = render(&scene, &RenderOptions::default(), &mut sink).unwrap();
        let holes = sink.rgba.iter().filter(|p| p[3] != 1.0).count();
        assert_eq!(
            holes, 0,
            "view {view}: {holes} pixels see background (eye {eye:?}, look {look:?})"
        );
        assert_eq!(stats.reyes_capped, 0);
        seen.displaced += stats.reyes_displaced;
        seen.beyond_bound += stats.reyes_displace_exceeded;
    }
    seen
}

fn grey() -> Material {
    Material::from_library("white", "constant", &[])
        .unwrap()
        .with_color(Vec3::new(0.5, 0.5, 0.5))
}

/// Amplitude of the noise displacement (of the unit radius).
const AMPLITUDE: f32 = 0.08;
/// Frequency of the noise (per unit of P).
const FREQUENCY: f32 = 3.0;

/// A grey material displaced by AMPLITUDE · (2·noise(FREQUENCY·P) − 1) along the
/// unit normal, bounded by AMPLITUDE.
fn noisy() -> Material {
    let text = format!(
        r#"[camera]
eye = [0, 0, 5]
look_at = [0, 0, 0]
[[displacement]]
name = "noisy"
output = "out"
[displacement.nodes]
q   = {{ type = "mul", a = "P", b = {FREQUENCY} }}
nz  = {{ type = "noise", P = "q" }}
h2  = {{ type = "mul", a = "nz", b = {} }}
h   = {{ type = "sub", a = "h2", b = {AMPLITUDE} }}
nn  = {{ type = "normalize", v = "N" }}
d   = {{ type = "mul", a = "nn", b = "h" }}
np  = {{ type = "add", a = "P", b = "d" }}
out = {{ type = "displacement", P = "np" }}
[[material]]
name = "grey"
shader = "constant"
color = [0.5, 0.5, 0.5]
displacement = "noisy"
displacement_bound = {AMPLITUDE}
"#,
        2.0 * AMPLITUDE
    );
    let s = Scene::from_toml_str(std::path::Path::new("noisy.toml"), &text).unwrap();
    s.materials[0].clone()
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_closed_patch_surface_sees_no_background() {
    no_background_from_inside(40, (0.45, 0.7), &grey(), |view, _| {
        Shape::Patches(cube_sphere(1 + view as u32 % 4))
    });
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_closed_mesh_of_quads_and_triangles_sees_no_background() {
    no_background_from_inside(30, (0.45, 0.7), &grey(), |view, rng| {
        Shape::Mesh(quad_box(1 + view as i64 % 5, rng))
    });
}

/// The noise really moves the surface by ≥ 5 % of the radius: its extremes over
/// the sphere, as the shader computes them.
#[test]
fn the_noise_displacement_is_at_least_five_percent_of_the_radius() {
    let mut rng = Rng(7);
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for _ in 0..20_000 {
        let p = rng.dir() * FREQUENCY;
        let h = 2.0 * AMPLITUDE * scanrender::shading::noise::noise1(p) - AMPLITUDE;
        (lo, hi) = (lo.min(h), hi.max(h));
    }
    assert!(hi - lo >= 0.1 && lo <= -0.05 && hi >= 0.05, "{lo} … {hi}");
}

// The eye stays further from the surface than the displacement bound: closer, no
// piece near the eye can be proved in front of the eye plane or outside the view
// (RenderMan's eye-splitting problem), and pieces would be dropped at the limit.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_a_displaced_closed_patch_surface_sees_no_background() {
    let seen = no_background_from_inside(24, (0.35, 0.55), &noisy(), |view, _| {
        Shape::Patches(cube_sphere(1 + view as u32 % 4))
    });
    assert!(seen.displaced > 0);
    assert_eq!(seen.beyond_bound, 0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_a_displaced_closed_mesh_sees_no_background() {
    let seen = no_background_from_inside(20, (0.35, 0.55), &noisy(), |view, rng| {
        Shape::Mesh(quad_box(1 + view as i64 % 5, rng))
    });
    assert!(seen.displaced > 0);
}
