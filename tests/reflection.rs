//! Issue 14, acceptance 4: reflection maps (Blinn & Newell; Foley §16.6). A mirror
//! sphere (`shinymetal`, Ka = Ks = 0, Kr = 1) reflecting a latitude–longitude map,
//! and the same environment as a cube map (six faces +x, −x, +y, −y, +z, −z stacked
//! in one image), against the analytic reflection lookup: the ray from the eye hits
//! the true sphere, is reflected about its normal, and the environment — a smooth
//! function of direction, so that bilinear filtering reproduces it — is evaluated
//! at the reflected direction.

mod common;

use glam::{DVec3, Vec3};
use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

/// The environment's colour in direction `r` (linear RGB).
fn env(r: DVec3) -> [f64; 3] {
    let r = r.normalize();
    [
        0.5 - 0.4 * r.x,
        0.2 + 0.6 * r.y.clamp(-1.0, 1.0).acos() / std::f64::consts::PI,
        0.5 + 0.4 * r.z,
    ]
}

fn write_exr(
    path: &std::path::Path,
    w: usize,
    h: usize,
    f: impl Fn(usize, usize) -> [f64; 3] + Sync,
) {
    exr::prelude::write_rgb_file(path, w, h, |x, y| {
        let c = f(x, y);
        (c[0] as f32, c[1] as f32, c[2] as f32)
    })
    .unwrap();
}

/// The lat-long map: s from the azimuth about +y (s = 0.5 towards −z), t from +y.
fn latlong_map(path: &std::path::Path) {
    let (w, h) = (256, 128);
    write_exr(path, w, h, |x, y| {
        let s = (x as f64 + 0.5) / w as f64;
        let t = (y as f64 + 0.5) / h as f64;
        let (th, ph) = (std::f64::consts::PI * t, std::f64::consts::TAU * (s - 0.5));
        env(DVec3::new(
            th.sin() * ph.sin(),
            th.cos(),
            -th.sin() * ph.cos(),
        ))
    });
}

/// The cube map: face k is what a 90° camera looking along its axis sees, with its
/// image up along the face's up vector (docs/shading.md, "Environment maps").
fn cube_map(path: &std::path::Path) {
    let n = 128;
    let faces = [
        (DVec3::X, DVec3::Y),
        (DVec3::NEG_X, DVec3::Y),
        (DVec3::Y, DVec3::NEG_Z),
        (DVec3::NEG_Y, DVec3::Z),
        (DVec3::Z, DVec3::Y),
        (DVec3::NEG_Z, DVec3::Y),
    ];
    write_exr(path, n, 6 * n, |x, y| {
        let (axis, up) = faces[y / n];
        let s = (x as f64 + 0.5) / n as f64;
        let t = ((y % n) as f64 + 0.5) / n as f64;
        env(axis + axis.cross(up) * (2.0 * s - 1.0) + up * (1.0 - 2.0 * t))
    });
}

fn srgb(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Renders the mirror sphere reflecting `map` in `hider`; returns the worst
/// difference from the analytic lookup over the interior pixels (sRGB, 0..1) and
/// their count.
fn mirror(dir: &std::path::Path, map: &str, hider: HiderKind) -> (f64, usize) {
    let (w, h) = (160usize, 160usize);
    let eye = Vec3::new(0.3, 0.8, 3.2);
    let text = format!(
        r#"[image]
width = {w}
height = {h}
samples = 4
filter = "box"
filter_width = 1.0
[render]
# Every sample shaded (the scan-line hider shades once per pixel and triangle at
# rate 1, which is not the mean of the pixel's reflections).
shading_rate = 0.25
[camera]
eye = [{}, {}, {}]
look_at = [0.0, 0.0, 0.0]
fov_y = 45.0
[[material]]
name = "mirror"
shader = "shinymetal"
Ka = 0.0
Ks = 0.0
Kr = 1.0
texturename = "{map}"
texture_filter = "bilinear"
[[object]]
type = "mesh"
file = "sphere.obj"
material = "mirror"
"#,
        eye.x, eye.y, eye.z
    );
    let path = common::write(dir, "mirror.toml", &text);
    let mut scene = Scene::load(&path).unwrap();
    scene.render.hider = hider;
    let proj = scene.camera.projection(w as u32, h as u32);
    let mut sink = MemorySink::default();
    render(&scene, &RenderOptions::default(), &mut sink).unwrap();
    let o = eye.as_dvec3();
    // The analytic lookup at raster (x, y), if the ray meets the sphere at an
    // incidence cosine of at least 0.3 (away from the silhouette).
    let lookup = |x: f64, y: f64| -> Option<[f64; 3]> {
        let q = proj.raster_to_camera(x, y, 1.0);
        let d = (proj.camera_to_world(q) - o).normalize();
        let b = o.dot(d);
        let disc = b * b - (o.length_squared() - 1.0);
        if disc <= 0.0 {
            return None;
        }
        let p = o + d * (-b - disc.sqrt());
        if -d.dot(p) < 0.3 {
            return None;
        }
        Some(env(d - 2.0 * d.dot(p) * p))
    };
    let (mut worst, mut n) = (0f64, 0usize);
    // The pixel's mean over a 4 × 4 grid of positions.
    let mean = |px: usize, py: usize| -> Option<[f64; 3]> {
        let mut want = [0f64; 3];
        for k in 0..16 {
            let (dx, dy) = ((k % 4) as f64 * 0.25 + 0.125, (k / 4) as f64 * 0.25 + 0.125);
            let c = lookup(px as f64 + dx, py as f64 + dy)?;
            for i in 0..3 {
                want[i] += c[i] / 16.0;
            }
        }
        Some(want)
    };
    for py in 0..h {
        for px in 0..w {
            let Some(want) = mean(px, py) else {
                continue;
            };
            if [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                .iter()
                .any(|&(dx, dy)| lookup(px as f64 + dx, py as f64 + dy).is_none())
            {
                continue;
            }
            let got = sink.rgba[py * w + px];
            for i in 0..3 {
                let e = (srgb(f64::from(got[i])) - srgb(want[i])).abs();
                if e > 2.0 / 255.0 {
                    eprintln!("  ({px}, {py}) channel {i}: {:.2}/255", e * 255.0);
                }
                worst = worst.max(e);
            }
            n += 1;
        }
    }
    (worst, n)
}

#[test]
fn a_mirror_sphere_matches_the_analytic_reflection_lookup() {
    let dir = tempfile::tempdir().unwrap();
    common::write(dir.path(), "sphere.obj", &common::sphere_obj(256, 128));
    latlong_map(&dir.path().join("latlong.exr"));
    cube_map(&dir.path().join("cube.exr"));
    for map in ["latlong.exr", "cube.exr"] {
        for hider in [HiderKind::Scanline, HiderKind::Reyes] {
            let (worst, n) = mirror(dir.path(), map, hider);
            eprintln!(
                "{map}, {hider:?}: {n} interior pixels, worst {:.2}/255 from the analytic lookup",
                worst * 255.0
            );
            assert!(n > 5000, "{n}");
            assert!(
                worst <= 2.0 / 255.0,
                "{map}, {hider:?}: {:.2}/255",
                worst * 255.0
            );
        }
    }
}
