//! Numerical stress of the camera, lights, normals and settings: the eye on a
//! surface and inside objects, lights inside objects, zero-length and reversed
//! normals, fov 0.001° and 179.9°, 1×N and N×1 images, 1 and 256 samples, extreme
//! shading rates and flatness. Each case renders in every hider, checks every
//! pixel and depth for NaN and infinity (no panic either), and prints each hider's
//! PSNR against the reference hider (`--nocapture`); the asserted floors are a
//! few dB under what is measured.

mod common;

use common::stress::*;

const IMAGE: &str = "width = 64\nheight = 48\nsamples = 16";
const VIEW: &str = "eye = [0.0, 4.0, 9.0]\nlook_at = [0.0, 1.3, 0.0]\nfov_y = 35.0";

const TEAPOT: &str = r#"[[object]]
type = "patches"
file = "scenes/data/teapot"
material = "clay"
transform = [{ rotate = [-90.0, 1.0, 0.0, 0.0] }]
"#;

const BUNNY: &str = r#"[[object]]
type = "mesh"
file = "scenes/data/bunny-lowres.obj"
material = "red"
transform = [{ translate = [2.5, 0.0, 0.0] }, { scale = [0.2, 0.2, 0.2] }]
"#;

fn floor() -> String {
    polygon(
        "green",
        &[
            [-6.0, 0.0, 6.0],
            [6.0, 0.0, 6.0],
            [6.0, 0.0, -6.0],
            [-6.0, 0.0, -6.0],
        ],
    )
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn the_eye_on_a_surface() {
    // The eye exactly in the floor's plane, looking along it and down at it.
    for (what, cam) in [
        (
            "eye in the floor, looking along it",
            "eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 50.0",
        ),
        (
            "eye in the floor, looking down",
            "eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, -1.0, 2.0]\nfov_y = 50.0",
        ),
    ] {
        let s = scene(IMAGE, cam, &format!("{}{TEAPOT}", floor()));
        all_hiders(what, &s, 30.0);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn the_eye_inside_objects() {
    for (what, cam) in [
        // Inside the teapot's body, looking at the spout's root.
        (
            "eye inside the teapot",
            "eye = [0.0, 1.2, 0.0]\nlook_at = [2.0, 1.2, 0.0]\nfov_y = 90.0\nnear = 0.01",
        ),
        // Inside the bunny.
        (
            "eye inside the bunny",
            "eye = [0.5, 0.25, 0.0]\nlook_at = [0.0, 0.25, 0.0]\nfov_y = 90.0\nnear = 0.01",
        ),
    ] {
        let s = scene(IMAGE, cam, &format!("{TEAPOT}{BUNNY}"));
        all_hiders(what, &s, 25.0);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn lights_inside_objects() {
    // A point light at the teapot's centre (lighting has no shadows: it lights the
    // inside of the body and, through it, everything with a normal facing it) and
    // one exactly on its surface.
    let lights = r#"[[light]]
type = "point"
position = [0.0, 1.2, 0.0]
intensity = 2.0
[[light]]
type = "point"
position = [0.0, 0.0, 0.0]
intensity = 1.0
"#;
    let s = scene(IMAGE, VIEW, &format!("{lights}{TEAPOT}{}", floor()));
    all_hiders("lights inside objects", &s, 30.0);
}

/// A square of two triangles with vertex normals `n` (OBJ).
fn square_obj(n: [f32; 3]) -> String {
    format!(
        "v -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nvn {} {} {}\nf 1//1 4//1 3//1\nf 1//1 3//1 2//1\n",
        n[0], n[1], n[2]
    )
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn zero_length_and_reversed_normals() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for (what, n) in [
        ("up normals", [0.0, 1.0, 0.0]),
        ("zero-length normals", [0.0, 0.0, 0.0]),
        ("reversed normals", [0.0, -1.0, 0.0]),
    ] {
        let obj = common::write(
            dir.path(),
            &format!("{}.obj", what.replace(' ', "-")),
            &square_obj(n),
        );
        let rest = format!(
            "[[object]]\ntype = \"mesh\"\nfile = \"{}\"\nmaterial = \"clay\"\n",
            obj.display()
        );
        let s = scene(
            IMAGE,
            "eye = [0.0, 2.0, 3.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 50.0",
            &rest,
        );
        outs.push((what, all_hiders(what, &s, 40.0)));
    }
    // A zero-length normal falls back to the geometric one: the image equals the
    // one with the right normals. A reversed normal is kept reversed: the library's
    // shaders face N forward against the geometric normal (RenderMan's
    // faceforward(N, I) uses Ng), so a normal pointing away from its triangle's
    // front lights the surface from behind — as in RenderMan; the difference is
    // printed.
    for (what, o) in &outs[1..] {
        for (a, b) in o.iter().zip(&outs[0].1) {
            let p = psnr(a, b);
            eprintln!("{what}, {:?}: {p:.2} dB against the up normals", a.hider);
            if *what == "zero-length normals" {
                assert!(p >= 60.0, "{what}, {:?}: {p:.2} dB", a.hider);
            }
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn extreme_fields_of_view() {
    // 0.001°: the frame is 1.6e-4 units high at 9 units — the teapot's surface
    // under a microscope; 179.9°: 0.01 above the floor looking down, the frame is
    // 23 units across there — almost the whole half-space in 64 pixels.
    for (what, cam) in [
        (
            "fov 0.001°",
            "eye = [0.0, 4.0, 9.0]\nlook_at = [0.3, 1.4, 1.8]\nfov_y = 0.001\nnear = 0.01",
        ),
        (
            "fov 179.9°",
            "eye = [0.3, 0.01, 0.2]\nlook_at = [0.3, -1.0, 0.2]\nup = [0.0, 0.0, -1.0]\nfov_y = 179.9\nnear = 0.001",
        ),
    ] {
        let s = scene(IMAGE, cam, &format!("{TEAPOT}{}", floor()));
        let outs = all_hiders(what, &s, 25.0);
        for o in &outs {
            let c = covered(o);
            eprintln!("{what}, {:?}: {:.1} % of the pixels covered", o.hider, 100.0 * c);
            assert!(c > 0.2, "{what}: {:?} covers {c}", o.hider);
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn one_pixel_wide_and_one_pixel_high_images() {
    for (w, h) in [(1, 64), (64, 1), (1, 1)] {
        let s = scene(
            &format!("width = {w}\nheight = {h}\nsamples = 16"),
            VIEW,
            &format!("{TEAPOT}{}", floor()),
        );
        let outs = all_hiders(&format!("{w}×{h}"), &s, 25.0);
        assert_eq!(outs[0].rgba.len(), (w * h) as usize);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn one_and_256_samples() {
    for spp in [1, 256] {
        let s = scene(
            &format!("width = 48\nheight = 36\nsamples = {spp}"),
            VIEW,
            &format!("{TEAPOT}{BUNNY}{}", floor()),
        );
        all_hiders(&format!("{spp} spp"), &s, 20.0);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn extreme_shading_rates_and_flatness() {
    for (what, render) in [
        ("shading rate 0.01", "shading_rate = 0.01"),
        ("shading rate 1000", "shading_rate = 1000.0"),
        ("flatness 0.001", "flatness = 0.001"),
        ("flatness 1000", "flatness = 1000.0"),
    ] {
        let s = scene(
            IMAGE,
            VIEW,
            &format!("[render]\n{render}\n{TEAPOT}{BUNNY}{}", floor()),
        );
        all_hiders(what, &s, 15.0);
    }
}
