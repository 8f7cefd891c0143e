//! Reyes acceptance 1: a camera inside a closed surface of bicubic patches sees no
//! background anywhere (no cracks between patches diced at different rates, nothing
//! lost at the eye plane), over many random views at 16 samples per pixel.

mod common;

use glam::Vec3;
use scanrender::camera::Camera;
use scanrender::geometry::bicubic::BezierPatch;
use scanrender::scene::{HiderKind, ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::{Material, Shader};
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

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn camera_inside_closed_patch_surface_sees_no_background() {
    let magenta = Vec3::new(1.0, 0.0, 1.0);
    let mut rng = Rng(12345);
    for view in 0..40 {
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
            },
            lights: vec![],
            materials: vec![Material {
                shader: Shader::Constant,
                color: Vec3::new(0.5, 0.5, 0.5),
                ..Material::default_named("white")
            }],
            objects: vec![Object {
                name: "sphere".into(),
                shape: Shape::Patches(cube_sphere(1 + view as i64 % 4)),
                material: 0,
                two_sided: true,
            }],
        };
        let mut sink = MemorySink::default();
        let stats = render(&scene, &RenderOptions::default(), &mut sink).unwrap();
        let holes = sink.rgba.iter().filter(|p| p[3] != 1.0).count();
        assert_eq!(
            holes, 0,
            "view {view}: {holes} pixels see background (eye {eye:?}, look {look:?})"
        );
        assert_eq!(stats.reyes_eye_dropped, 0);
    }
}
