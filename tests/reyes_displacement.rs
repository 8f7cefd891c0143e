//! Surface detail, acceptance 4 (second half): a sphere displaced by a constant d
//! along its normal in the Reyes hider has a silhouette radius within 0.5 px of that
//! of a sphere of radius r + d — the surface really moves (true displacement, not
//! bump mapping), by the amount the shader says.
//!
//! The sphere is the closed bicubic "cube sphere" (control points on the unit sphere,
//! the surface slightly inside), so its own radius r is measured the same way, from
//! an undisplaced render: the silhouette radius is half the chord through the image
//! centre (the sum of pixel coverage along the centre rows and columns, box filter of
//! one pixel), turned into a radius with the perspective of a sphere seen from
//! distance D (sin α = R / D).

use glam::{Mat4, Vec3};
use scanrender::camera::Camera;
use scanrender::filter::FilterKind;
use scanrender::geometry::sphere::cube_sphere;
use scanrender::scene::{HiderKind, ImageSettings, Object, RenderSettings, Scene, Shape};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions};

const SIZE: u32 = 256;
const D: f32 = 10.0;
const FOV_Y: f32 = 14.6;

/// The material: constant grey, displaced by `d` along the unit normal.
fn material(d: f32, bound: f32) -> scanrender::shading::Material {
    let text = format!(
        r#"[camera]
eye = [0, 0, 5]
look_at = [0, 0, 0]
[[displacement]]
name = "push"
output = "out"
[displacement.nodes]
nn  = {{ type = "normalize", v = "N" }}
off = {{ type = "mul", a = "nn", b = {d} }}
np  = {{ type = "add", a = "P", b = "off" }}
out = {{ type = "displacement", P = "np" }}
[[material]]
name = "grey"
shader = "constant"
color = [0.5, 0.5, 0.5]
displacement = "push"
displacement_bound = {bound}
"#
    );
    let s = Scene::from_toml_str(std::path::Path::new("push.toml"), &text).unwrap();
    s.materials[0].clone()
}

/// Silhouette radii (pixels) along +x, −x, +y, −y: half-chords of the centre rows
/// and columns, split at the centre.
fn silhouette_radii(d: f32, shading_rate: f32) -> ([f64; 4], u64) {
    let (px, stats) = render_sphere(d, d.abs(), shading_rate);
    let n = SIZE as usize;
    let a = |x: usize, y: usize| f64::from(px[y * n + x][3]);
    let h = n / 2;
    // Rows h−1 and h straddle the centre line; average their half-chords.
    let mut r = [0.0; 4];
    for k in [h - 1, h] {
        r[0] += (h..n).map(|x| a(x, k)).sum::<f64>() / 2.0;
        r[1] += (0..h).map(|x| a(x, k)).sum::<f64>() / 2.0;
        r[2] += (0..h).map(|y| a(k, y)).sum::<f64>() / 2.0;
        r[3] += (h..n).map(|y| a(k, y)).sum::<f64>() / 2.0;
    }
    assert_eq!(stats.reyes_displace_exceeded, 0);
    (r, stats.reyes_displaced)
}

/// The cube sphere displaced by `d` (bound `bound`) at `shading_rate`.
fn render_sphere(
    d: f32,
    bound: f32,
    shading_rate: f32,
) -> (Vec<[f32; 4]>, scanrender::stats::Stats) {
    let scene = Scene {
        image: ImageSettings {
            width: SIZE,
            height: SIZE,
            samples: 16,
            background: Vec3::ZERO,
            filter: FilterKind::Box,
            filter_width: 1.0,
            seed: 3,
        },
        render: RenderSettings {
            hider: HiderKind::Reyes,
            shading_rate,
            ..RenderSettings::default()
        },
        origin: glam::DVec3::ZERO,
        camera: Camera {
            eye: Vec3::new(0.0, 0.0, D),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y: FOV_Y,
            near: 0.1,
            far: 100.0,
            view: None,
        },
        lights: vec![],
        atmosphere: None,
        materials: vec![material(d, bound)],
        objects: vec![Object {
            name: "sphere".into(),
            shape: Shape::Patches(cube_sphere(4)),
            material: 0,
            two_sided: false,
            shading_rate: None,
            transform: Mat4::IDENTITY,
            parametric: Default::default(),
        }],
        ..Default::default()
    };
    let mut sink = MemorySink::default();
    let stats = render(&scene, &RenderOptions::default(), &mut sink).unwrap();
    (sink.rgba, stats)
}

/// Focal length in pixels.
fn focal() -> f64 {
    f64::from(SIZE) / 2.0 / (f64::from(FOV_Y).to_radians() / 2.0).tan()
}

/// Radius of the sphere whose silhouette radius is `px` pixels, and back.
fn radius_of(px: f64) -> f64 {
    f64::from(D) * (px / focal()).atan().sin()
}
fn pixels_of(radius: f64) -> f64 {
    focal() * (radius / f64::from(D)).asin().tan()
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn constant_displacement_moves_the_silhouette_to_r_plus_d() {
    // (At shading rate 4 the error reaches 0.44 px: micropolygons 2 px across
    // that are seen edge-on at the rim span a wide arc, diced at the undisplaced
    // surface's rates as in RenderMan, and their chord falls inside the circle.)
    for (d, rate) in [(0.05, 1.0), (0.12, 1.0), (-0.06, 0.5)] {
        // r measured as r + d is, at the same shading rate.
        let (r0, moved0) = silhouette_radii(0.0, rate);
        assert!(moved0 > 0, "a zero displacement still runs the shader");
        let (rd, moved) = silhouette_radii(d, rate);
        assert!(moved > 0);
        for k in 0..4 {
            let expected = pixels_of(radius_of(r0[k]) + f64::from(d));
            let err = rd[k] - expected;
            println!(
                "d = {d}, rate {rate}, direction {k}: r = {:.3} px, r(d) = {:.3} px, expected {expected:.3} px, error {err:+.3} px",
                r0[k], rd[k]
            );
            assert!(
                err.abs() <= 0.5,
                "d = {d}: silhouette radius {} px, expected {expected} px (r = {} px)",
                rd[k],
                r0[k]
            );
        }
        // The displacement is visible: several pixels at this scale.
        assert!((rd[0] - r0[0]).abs() > 4.0);
    }
}

/// A displacement further than its declared bound is counted and warned once.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn a_point_beyond_its_displacement_bound_is_counted_and_warned_once() {
    let (_, stats) = render_sphere(0.1, 0.02, 1.0);
    assert!(stats.reyes_displace_exceeded > 0);
    assert_eq!(stats.reyes_displace_exceeded, stats.reyes_displaced);
    let w: Vec<_> = stats
        .warnings
        .iter()
        .filter(|w| w.contains("displacement_bound"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", stats.warnings);
    // Within it: none.
    let (_, stats) = render_sphere(0.1, 0.1, 1.0);
    assert_eq!(stats.reyes_displace_exceeded, 0);
    assert!(stats
        .warnings
        .iter()
        .all(|w| !w.contains("displacement_bound")));
}
