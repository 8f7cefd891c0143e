//! No NaN or infinity anywhere in the image or depth (issue 4, acceptance 3): the
//! Newell teapot, teacup and teaspoon from many views, including straight down onto
//! the lid and straight up at the bottom, where whole patch rows collapse to a
//! point and the normals come from the limit fallbacks.

use std::path::Path;

use glam::{DVec3, Vec3};
use scanrender::camera::Camera;
use scanrender::filter::FilterKind;
use scanrender::geometry::bicubic::BezierPatch;
use scanrender::scene::{load_teaset, HiderKind, ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::{Light, Material};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn dir(&mut self) -> DVec3 {
        let z = 2.0 * self.unit() - 1.0;
        let a = std::f64::consts::TAU * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * a.cos(), r * a.sin(), z)
    }
}

const W: u32 = 96;
const H: u32 = 72;

fn teaset(name: &str) -> Vec<BezierPatch> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/data")
        .join(name);
    load_teaset(&path).unwrap()
}

/// A camera at `eye` looking at `at`, with an up vector that is never parallel to
/// the view direction.
fn camera(eye: DVec3, at: DVec3, fov_y: f32) -> Camera {
    let d = (at - eye).normalize();
    let up = [DVec3::Z, DVec3::Y, DVec3::X]
        .into_iter()
        .find(|u| u.cross(d).length() > 0.3)
        .unwrap();
    Camera {
        eye: eye.as_vec3(),
        look_at: at.as_vec3(),
        up: up.as_vec3(),
        fov_y,
        near: 0.01,
        far: 100.0,
        view: None,
    }
}

/// Reconstruction for a render: a width-1 box makes alpha exactly the pixel's own
/// coverage (so depth, the nearest of the pixel's own samples, is +∞ exactly where
/// alpha is 0); the default Gaussian of width 2 spreads samples over neighbours.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Recon {
    Box1,
    Gaussian2,
}

fn scene(patches: &[BezierPatch], camera: Camera, hider: HiderKind, recon: Recon) -> Scene {
    let (filter, filter_width) = match recon {
        Recon::Box1 => (FilterKind::Box, 1.0),
        Recon::Gaussian2 => (FilterKind::Gaussian, 2.0),
    };
    Scene {
        image: ImageSettings {
            width: W,
            height: H,
            samples: 16,
            filter,
            filter_width,
            ..Default::default()
        },
        render: RenderSettings {
            hider,
            ..Default::default()
        },
        origin: glam::DVec3::ZERO,
        camera,
        lights: vec![
            Light::ambient(Vec3::ONE, 0.1),
            Light::distant(Vec3::new(-0.4, -1.0, -0.6), Vec3::ONE, 0.9),
            Light::distant(Vec3::new(0.3, 1.0, 0.2), Vec3::ONE, 0.4),
        ],
        atmosphere: None,
        materials: vec![Material::default_named("porcelain").with_color(Vec3::new(0.9, 0.5, 0.3))],
        objects: vec![Object {
            name: "teaset".into(),
            shape: Shape::Patches(patches.to_vec()),
            material: 0,
            two_sided: true,
            shading_rate: None,
            transform: glam::Mat4::IDENTITY,
            parametric: Default::default(),
        }],
        ..Default::default()
    }
}

/// Renders and checks every pixel; returns the alpha at the image centre.
fn check(patches: &[BezierPatch], cam: Camera, hider: HiderKind, recon: Recon, what: &str) -> f32 {
    let sc = scene(patches, cam, hider, recon);
    let mut sink = MemorySink::default();
    render(&sc, &RenderOptions::default(), &mut sink).unwrap();
    let mut covered = 0;
    for (i, (p, &z)) in sink.rgba.iter().zip(&sink.z).enumerate() {
        let (x, y) = (i % W as usize, i / W as usize);
        assert!(
            p.iter().all(|c| c.is_finite()),
            "{what}: pixel ({x}, {y}) = {p:?}"
        );
        assert!((0.0..=1.0 + 1e-6).contains(&p[3]), "{what}: alpha {}", p[3]);
        assert!(!z.is_nan(), "{what}: depth NaN at ({x}, {y})");
        if z.is_infinite() {
            // No own sample hit: zero coverage with the box; with the Gaussian,
            // neighbours' samples may still give some alpha, but never full.
            let ok = match recon {
                Recon::Box1 => p[3] == 0.0,
                Recon::Gaussian2 => p[3] < 1.0,
            };
            assert!(
                z > 0.0 && ok,
                "{what} ({recon:?}): depth {z} at ({x}, {y}) where alpha is {}",
                p[3]
            );
        } else {
            assert!(z > 0.0, "{what}: depth {z} at ({x}, {y})");
        }
        if p[3] > 0.0 {
            covered += 1;
        }
    }
    assert!(covered > 0, "{what}: the object is in view");
    sink.rgba[(H / 2 * W + W / 2) as usize][3]
}

/// `up` is the model's up axis, `axis` a point on its axis of revolution.
fn views_of(name: &str, up: DVec3, axis: DVec3) {
    let patches = teaset(name);
    let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
    for p in &patches {
        for c in &p.cp {
            lo = lo.min(c.as_dvec3());
            hi = hi.max(c.as_dvec3());
        }
    }
    let centre = (lo + hi) * 0.5;
    let r = (hi - lo).max_element();
    let (top, bottom) = (hi.dot(up), lo.dot(up));
    let on_axis = |h: f64| axis - up * axis.dot(up) + up * h;

    // Straight down onto the lid and straight up at the bottom, along the axis,
    // with both hiders: the collapsed patch rows are at the centre of the image.
    let down = camera(on_axis(top + 2.0 * r), on_axis(bottom), 30.0);
    let up_cam = camera(on_axis(bottom - 2.0 * r), on_axis(top), 30.0);
    for hider in [HiderKind::Scanline, HiderKind::Reference] {
        for recon in [Recon::Box1, Recon::Gaussian2] {
            let a = check(
                &patches,
                down.clone(),
                hider,
                recon,
                &format!("{name} down"),
            );
            if name == "teapot" {
                assert_eq!(a, 1.0, "{name}: the lid top covers the image centre");
            }
            let a = check(
                &patches,
                up_cam.clone(),
                hider,
                recon,
                &format!("{name} up"),
            );
            // (The teacup has a see-through hole around its axis; the spoon is
            // thin.)
            if name == "teapot" {
                assert_eq!(a, 1.0, "{name}: the bottom covers the image centre");
            }
        }
    }
    // Close to the axis from just above and below (big, near-degenerate pieces).
    check(
        &patches,
        camera(on_axis(top + 0.3 * r), on_axis(bottom), 60.0),
        HiderKind::Scanline,
        Recon::Box1,
        &format!("{name} close down"),
    );
    check(
        &patches,
        camera(on_axis(bottom - 0.3 * r), on_axis(top), 60.0),
        HiderKind::Scanline,
        Recon::Box1,
        &format!("{name} close up"),
    );
    // Random views around the object, some close enough that patches cross the
    // near plane, and a few from inside its bounding box.
    let mut rng = Rng(name.len() as u64 * 0x1234_5678);
    for v in 0..24 {
        let dist = match v % 4 {
            0 => 0.3,
            1 => 0.8,
            _ => 1.5 + 2.0 * rng.unit(),
        };
        let eye = centre + rng.dir() * (dist * r);
        let at = centre + rng.dir() * (0.2 * r);
        let fov = (20.0 + 50.0 * rng.unit()) as f32;
        check(
            &patches,
            camera(eye, at, fov),
            HiderKind::Scanline,
            [Recon::Box1, Recon::Gaussian2][v % 2],
            &format!("{name} view {v}"),
        );
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn teapot_is_finite_from_every_view() {
    views_of("teapot", DVec3::Z, DVec3::ZERO);
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn teacup_is_finite_from_every_view() {
    views_of("teacup", DVec3::Y, DVec3::ZERO);
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn teaspoon_is_finite_from_every_view() {
    // The spoon lies along y; its bowl opens towards +z.
    views_of("teaspoon", DVec3::Z, DVec3::new(0.0, -0.4, 0.0));
}
