//! Reyes acceptance 1: a camera inside a closed surface of bicubic patches sees no
//! background anywhere (no cracks between patches diced at different rates, nothing
//! lost at the eye plane), over many random views at 16 samples per pixel. The same
//! for a closed triangle mesh whose quads are partly diced as bilinear patches
//! (paired triangles) next to lone triangles.

mod common;

use glam::Vec3;
use scanrender::camera::Camera;
use scanrender::geometry::bicubic::BezierPatch;
use scanrender::geometry::mesh::TriangleMesh;
use scanrender::scene::{HiderKind, ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::Material;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

/// A "cube sphere": each cube face is k×k bicubic patches whose control points are
/// integer cube-lattice points pushed onto the unit sphere. Neighbouring patches
/// (also across cube edges) compute shared control points from the same integer
/// triple, so they share them bit for bit and the surface is closed.
fn cube_sphere(k: i64) -> Vec<BezierPatch> {
    let n = 3 * k;
    let c = |u: i64| 2 * u - n;
    let face = |f: usize, u: i64, v: i64| -> [i64; 3] {
        match f {
            0 => [n, c(u), c(v)],
            1 => [-n, c(v), c(u)],
            2 => [c(v), n, c(u)],
            3 => [c(u), -n, c(v)],
            4 => [c(u), c(v), n],
            _ => [c(v), c(u), -n],
        }
    };
    let point = |q: [i64; 3]| {
        let v = glam::DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        v.normalize().as_vec3()
    };
    let mut out = Vec::new();
    for f in 0..6 {
        for b in 0..k {
            for a in 0..k {
                let mut cp = [Vec3::ZERO; 16];
                for j in 0..4 {
                    for i in 0..4 {
                        cp[4 * j as usize + i as usize] = point(face(f, 3 * a + i, 3 * b + j));
                    }
                }
                out.push(BezierPatch { cp });
            }
        }
    }
    out
}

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

/// Renders `views` random views from inside the unit ball (near a wall, looking
/// anywhere) of the closed surface `shape(view, rng)` and asserts that no pixel sees
/// the background.
fn no_background_from_inside(views: u64, shape: impl Fn(u64, &mut Rng) -> Shape) {
    let magenta = Vec3::new(1.0, 0.0, 1.0);
    let mut rng = Rng(12345);
    for view in 0..views {
        // Near a wall: 0.45–0.7 of the way to the control points (the k = 1 surface is at ≥ 0.8), looking anywhere (often at the wall).
        let eye = rng.dir() * (0.45 + 0.25 * rng.next());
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
            materials: vec![Material::from_library("white", "constant", &[])
                .unwrap()
                .with_color(Vec3::new(0.5, 0.5, 0.5))],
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
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_closed_patch_surface_sees_no_background() {
    no_background_from_inside(40, |view, _| {
        Shape::Patches(cube_sphere(1 + view as i64 % 4))
    });
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_closed_mesh_of_quads_and_triangles_sees_no_background() {
    no_background_from_inside(30, |view, rng| {
        Shape::Mesh(quad_box(1 + view as i64 % 5, rng))
    });
}
