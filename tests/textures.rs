//! Image textures and bump mapping against references: Foley's Fig. 17.12 with
//! numbers (point, bilinear, trilinear, summed-area table and EWA on a plane to the
//! horizon against a densely point-sampled render), an exact lat-long mapping on a
//! sphere, Blinn's bump mapping (Eq. 16.23) against its closed form in every hider,
//! and an unused textured material that needs no file.

mod common;

use std::path::Path;

use common::*;
use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

fn run(path: &Path, text: &str, hider: HiderKind, samples: u32, rate: f32) -> (MemorySink, Stats) {
    let mut s = Scene::from_toml_str(path, text).unwrap();
    s.render.hider = hider;
    s.image.samples = samples;
    s.render.shading_rate = rate;
    let mut sink = MemorySink::default();
    let st = render(&s, &RenderOptions::default(), &mut sink).unwrap();
    (sink, st)
}

/// A 1024² checkerboard of 16 × 16 squares (8-bit grey, sRGB).
fn checker_png(dir: &Path) {
    let img = image::GrayImage::from_fn(1024, 1024, |x, y| {
        image::Luma([if (x / 64 + y / 64) % 2 == 0 { 255 } else { 0 }])
    });
    img.save(dir.join("checker.png")).unwrap();
}

const PLANE_OBJ: &str = "v -20 0 20\nv 20 0 20\nv 20 0 -400\nv -20 0 -400\nvt 0 0\nvt 8 0\nvt 8 84\nvt 0 84\nf 1/1 2/2 3/3 4/4\n";

fn plane_scene(filter: &str) -> String {
    format!(
        r#"[image]
width = 240
height = 120
background = [0.3, 0.4, 0.6]
filter = "box"
filter_width = 1.0
[camera]
eye = [0.0, 1.0, 0.0]
look_at = [0.0, 0.75, -10.0]
fov_y = 40.0
near = 0.1
far = 1000.0
[[material]]
name = "tex"
output = "out"
[material.nodes]
c   = {{ type = "texture", file = "checker.png", filter = "{filter}" }}
out = {{ type = "surface", Ci = "c", Oi = [1, 1, 1] }}
[[object]]
type = "mesh"
file = "plane.obj"
material = "tex"
"#
    )
}

#[test]
fn fig_17_12_filters_against_a_dense_reference() {
    let dir = tempfile::tempdir().unwrap();
    checker_png(dir.path());
    write(dir.path(), "plane.obj", PLANE_OBJ);
    let path = dir.path().join("s.toml");
    // The reference: 256 point samples per pixel, each shaded (rate < 1).
    let (reference, _) = run(&path, &plane_scene("point"), HiderKind::Scanline, 256, 0.25);
    let (w, h) = (reference.width as usize, reference.height as usize);
    // Rows of the plane: from the first covered row (the horizon) down; the far
    // half is the upper half of them.
    let top = (0..h)
        .find(|&y| {
            reference.rgba[y * w..(y + 1) * w]
                .iter()
                .any(|p| p[0] > 0.6 || p[0] < 0.2)
        })
        .unwrap();
    let mid = (top + h) / 2;
    let rows = |img: &MemorySink, a: usize, b: usize| img.rgba[a * w..b * w].to_vec();
    let mut table = Vec::new();
    for spp in [1u32, 4] {
        let mut psnr = std::collections::BTreeMap::new();
        for f in ["point", "bilinear", "trilinear", "sat", "ewa"] {
            let (img, st) = run(&path, &plane_scene(f), HiderKind::Scanline, spp, 1.0);
            assert!(st.points_shaded > 0);
            let all = psnr_srgb(&rows(&img, top, h), &rows(&reference, top, h));
            let far = psnr_srgb(&rows(&img, top, mid), &rows(&reference, top, mid));
            let near = psnr_srgb(&rows(&img, mid, h), &rows(&reference, mid, h));
            table.push(format!("| {spp} | {f} | {all:.2} | {far:.2} | {near:.2} |"));
            psnr.insert(f, (all, far));
        }
        assert!(
            psnr["trilinear"].0 >= psnr["point"].0 + 6.0,
            "{spp} spp: trilinear {:.2} dB vs point {:.2} dB",
            psnr["trilinear"].0,
            psnr["point"].0
        );
        assert!(
            psnr["ewa"].1 > psnr["trilinear"].1,
            "{spp} spp, far half: EWA {:.2} dB vs trilinear {:.2} dB",
            psnr["ewa"].1,
            psnr["trilinear"].1
        );
    }
    println!("| spp | filter | PSNR plane (dB) | far half | near half |");
    println!("|---|---|---:|---:|---:|");
    for r in table {
        println!("{r}");
    }
}

#[test]
fn a_lat_long_texture_on_a_sphere_maps_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (tw, tht) = (32u32, 16u32);
    let texel = |x: u32, y: u32| {
        [
            (x * 7 + y * 3) as u8 * 3,
            (x * 5 + 40) as u8,
            (y * 13 + 7) as u8,
        ]
    };
    image::RgbImage::from_fn(tw, tht, |x, y| image::Rgb(texel(x, y)))
        .save(dir.path().join("ll.png"))
        .unwrap();
    write(dir.path(), "sphere.obj", &sphere_obj(256, 128));
    let (w, h) = (160usize, 160usize);
    let eye = glam::Vec3::new(0.3, 0.8, 3.2);
    let text = format!(
        r#"[image]
width = {w}
height = {h}
samples = 4
filter = "box"
filter_width = 1.0
[camera]
eye = [{}, {}, {}]
look_at = [0.0, 0.0, 0.0]
fov_y = 45.0
[[material]]
name = "m"
output = "out"
[material.nodes]
c   = {{ type = "texture", file = "ll.png", filter = "point" }}
out = {{ type = "surface", Ci = "c", Oi = [1, 1, 1] }}
[[object]]
type = "mesh"
file = "sphere.obj"
material = "m"
"#,
        eye.x, eye.y, eye.z
    );
    let path = dir.path().join("s.toml");
    let scene = Scene::from_toml_str(&path, &text).unwrap();
    let proj = scene.camera.projection(w as u32, h as u32);
    let (img, _) = run(&path, &text, HiderKind::Scanline, 4, 1.0);
    let srgb = |b: u8| {
        let v = f32::from(b) / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    // The texel the true sphere shows at raster (x, y), if the ray hits it.
    let texel_at = |x: f64, y: f64| -> Option<(u32, u32)> {
        let q = proj.raster_to_camera(x, y, 1.0);
        let dir = (proj.camera_to_world(q) - eye.as_dvec3()).normalize();
        let o = eye.as_dvec3();
        let b = o.dot(dir);
        let disc = b * b - (o.length_squared() - 1.0);
        if disc < 1e-3 {
            return None;
        }
        let p = o + dir * (-b - disc.sqrt());
        let theta = p.y.clamp(-1.0, 1.0).acos();
        let ph = p.x.atan2(-p.z).rem_euclid(std::f64::consts::TAU);
        let s = ph / std::f64::consts::TAU;
        let t = theta / std::f64::consts::PI;
        Some((
            ((s * f64::from(tw)) as u32).min(tw - 1),
            ((t * f64::from(tht)) as u32).min(tht - 1),
        ))
    };
    let (mut interior, mut right) = (0, 0);
    for py in 0..h {
        for px in 0..w {
            let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.5, 0.5)]
                .map(|(dx, dy)| texel_at(px as f64 + dx, py as f64 + dy));
            let Some(t0) = corners[0] else { continue };
            if corners.iter().any(|c| *c != Some(t0)) {
                continue;
            }
            interior += 1;
            let want = texel(t0.0, t0.1).map(srgb);
            let got = img.rgba[py * w + px];
            if (0..3).all(|k| (got[k] - want[k]).abs() < 1e-3) {
                right += 1;
            }
        }
    }
    let frac = f64::from(right) / f64::from(interior);
    println!(
        "{right} of {interior} interior pixels show the expected texel ({:.3} %)",
        100.0 * frac
    );
    assert!(interior > 5000);
    assert!(frac >= 0.99, "{frac}");
}

/// A plane y = 0 with (u, v) = (x, z) over [0, 4]², bump-mapped by
/// h = A·sin(ω u)·cos(ω v), lit by one distant light, unlit otherwise.
fn bump_scene(hider: &str) -> String {
    format!(
        r#"[image]
width = 128
height = 128
samples = 16
filter = "box"
filter_width = 1.0
[render]
hider = "{hider}"
shading_rate = 0.5
[camera]
eye = [2.0, 20.0, 2.0001]
look_at = [2.0, 0.0, 2.0]
up = [0.0, 0.0, -1.0]
fov_y = 11.0
near = 1.0
[[light]]
type = "distant"
direction = [-0.3, -1.0, 0.2]
[[material]]
name = "m"
output = "out"
[material.nodes]
su  = {{ type = "mul", a = "u", b = 0.9 }}
sv  = {{ type = "mul", a = "v", b = 0.7 }}
a   = {{ type = "sin", a = "su" }}
b   = {{ type = "cos", a = "sv" }}
ab  = {{ type = "mul", a = "a", b = "b" }}
h   = {{ type = "mul", a = "ab", b = 0.3 }}
nb  = {{ type = "bump", height = "h" }}
nf  = {{ type = "faceforward", N = "nb", I = "I" }}
d   = {{ type = "diffuse", N = "nf" }}
out = {{ type = "surface", Ci = "d", Oi = [1, 1, 1] }}
[[object]]
type = "mesh"
file = "plane.obj"
material = "m"
"#
    )
}

#[test]
fn bump_mapping_matches_eq_16_23_in_every_hider() {
    let dir = tempfile::tempdir().unwrap();
    // (u, v) = (x, z): OBJ vt v = 1 − t, so t = z needs vt v = 1 − z.
    write(
        dir.path(),
        "plane.obj",
        "v 0 0 0\nv 4 0 0\nv 4 0 4\nv 0 0 4\nvt 0 1\nvt 4 1\nvt 4 -3\nvt 0 -3\nf 1/1 4/4 3/3 2/2\n",
    );
    let path = dir.path().join("s.toml");
    for hider in ["scanline", "reference", "reyes"] {
        let text = bump_scene(hider);
        let scene = Scene::from_toml_str(&path, &text).unwrap();
        let (w, h) = (scene.image.width as usize, scene.image.height as usize);
        let proj = scene.camera.projection(w as u32, h as u32);
        let mut sink = MemorySink::default();
        render(&scene, &RenderOptions::default(), &mut sink).unwrap();
        let l = -glam::DVec3::new(-0.3, -1.0, 0.2).normalize();
        // The analytic shading (Eq. 16.23 on the plane: N' = (−h_u, 1, −h_v)),
        // averaged over the pixel like the box filter does.
        let shade = |x: f64, y: f64| -> Option<f64> {
            let e = proj.camera_to_world(proj.raster_to_camera(x, y, 1.0));
            let o = glam::DVec3::new(2.0, 20.0, 2.0001);
            let d = e - o;
            let p = o + d * (-o.y / d.y);
            let (u, v) = (p.x, p.z);
            if !(0.05..3.95).contains(&u) || !(0.05..3.95).contains(&v) {
                return None;
            }
            let hu = 0.3 * 0.9 * (0.9 * u).cos() * (0.7 * v).cos();
            let hv = -0.3 * 0.7 * (0.9 * u).sin() * (0.7 * v).sin();
            let n = glam::DVec3::new(-hu, 1.0, -hv).normalize();
            Some(n.dot(l).max(0.0))
        };
        let (mut n, mut worst) = (0, 0f64);
        for py in 0..h {
            for px in 0..w {
                let mut sum = 0.0;
                let mut ok = true;
                for k in 0..16 {
                    let (dx, dy) = ((k % 4) as f64 * 0.25 + 0.125, (k / 4) as f64 * 0.25 + 0.125);
                    match shade(px as f64 + dx, py as f64 + dy) {
                        Some(v) => sum += v,
                        None => ok = false,
                    }
                }
                if !ok {
                    continue;
                }
                let want = sum / 16.0;
                let got = f64::from(sink.rgba[py * w + px][0]);
                n += 1;
                worst = worst.max((got - want).abs());
            }
        }
        println!(
            "{hider}: {n} interior pixels, worst |Δ| = {:.4} ({:.2}/255)",
            worst,
            worst * 255.0
        );
        assert!(n > 10_000, "{hider}: {n}");
        assert!(worst <= 2.0 / 255.0, "{hider}: {worst}");
    }
}

#[test]
fn an_unused_textured_material_needs_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = square_scene(
        "[[material]]\nname = \"painted\"\nshader = \"paintedplastic\"\ntexturename = \"gone.png\"\n",
    );
    let path = write(dir.path(), "s.toml", &text);
    let o = render_cli(&path, &dir.path().join("o.png"), &["--stats", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("textures                        0  (0 bytes, 0 lookups)"),
        "{err}"
    );
    // Used, the same material needs its file.
    let used = text.replace("material = \"white\"", "material = \"painted\"");
    let path = write(dir.path(), "u.toml", &used);
    let o = render_cli(&path, &dir.path().join("u.png"), &["--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("gone.png"));
}
