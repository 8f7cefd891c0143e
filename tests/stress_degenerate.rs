//! Numerical stress of degenerate geometry: grazing planes, slivers and
//! zero-area triangles, sub-pixel primitives, huge triangles through the near plane
//! and behind the eye, and patches with coincident control points seen down their
//! pole. Each case renders in every hider, checks every pixel and depth for NaN and
//! infinity (no panic either), and prints each hider's PSNR against the reference
//! hider (`--nocapture`); the asserted floors are a few dB under what is measured.

mod common;

use common::stress::*;

const IMAGE: &str = "width = 64\nheight = 48\nsamples = 16";

/// The teapot's 32 patches, turned y-up (as in scenes/teapot-patches.toml).
const TEAPOT: &str = r#"[[object]]
type = "patches"
file = "scenes/data/teapot"
material = "clay"
transform = [{ rotate = [-90.0, 1.0, 0.0, 0.0] }]
"#;

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn grazing_planes() {
    // A plane 100 units across seen from 0.005 above it: at the image centre the
    // view ray meets it at 0.03°; the horizon runs through the frame.
    let plane = polygon(
        "red",
        &[
            [-50.0, 0.0, 50.0],
            [50.0, 0.0, 50.0],
            [50.0, 0.0, -50.0],
            [-50.0, 0.0, -50.0],
        ],
    );
    // And one seen edge-on from the side, 1e-4 off its own plane.
    let edge_on = polygon(
        "green",
        &[
            [-1.0, -1.0, -3.0],
            [1.0, -1.0, -3.0],
            [1.0, 1.0, -3.0],
            [-1.0, 1.0, -3.0],
        ],
    );
    let s = scene(
        IMAGE,
        "eye = [0.0, 0.005, 0.0]\nlook_at = [0.0, 0.005, -10.0]\nfov_y = 40.0\nnear = 0.001",
        &plane,
    );
    all_hiders("grazing plane", &s, 30.0);
    let s = scene(
        IMAGE,
        "eye = [5.0, 0.0, -3.0001]\nlook_at = [0.0, 0.0, -3.0]\nfov_y = 40.0",
        &edge_on,
    );
    all_hiders("plane edge-on", &s, 30.0);
}

/// An OBJ of slivers and zero-area triangles: a disc fanned into 512 slivers (each
/// 0.012° wide at its apex), triangles with collinear and repeated vertices, and a
/// 1e-6-thin sliver across the frame.
fn degenerate_obj() -> String {
    let mut v = vec!["v 0 0 0".to_string()];
    let n = 512;
    for k in 0..=n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        v.push(format!("v {:?} {:?} 0", a.cos(), a.sin()));
    }
    let mut f: Vec<String> = (0..n).map(|k| format!("f 1 {} {}", k + 2, k + 3)).collect();
    let b = v.len() + 1;
    v.extend(
        [
            "v -1.5 -1.2 0.1",
            "v 0 0 0.1",
            "v 1.5 1.2 0.1", // collinear
            "v 1.5 -1.2 0.1",
            "v -1.8 0.5 0.2",
            "v 1.8 0.5000001 0.2",
            "v 0 0.5 0.2", // a sliver
        ]
        .map(String::from),
    );
    f.push(format!("f {} {} {}", b, b + 1, b + 2));
    f.push(format!("f {} {} {}", b + 3, b + 3, b));
    f.push(format!("f {} {} {}", b + 1, b + 1, b + 1));
    f.push(format!("f {} {} {}", b + 4, b + 5, b + 6));
    v.join("\n") + "\n" + &f.join("\n") + "\n"
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn slivers_and_zero_area_triangles() {
    let dir = tempfile::tempdir().unwrap();
    let obj = common::write(dir.path(), "degenerate.obj", &degenerate_obj());
    let rest = format!(
        "[[object]]\ntype = \"mesh\"\nfile = \"{}\"\nmaterial = \"clay\"\n",
        obj.display()
    );
    let s = scene(
        IMAGE,
        "eye = [0.2, 0.3, 4.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0",
        &rest,
    );
    let outs = all_hiders("slivers and zero-area triangles", &s, 30.0);
    // The fan covers its disc without cracks: the disc's inner pixels are all
    // fully covered.
    for o in &outs {
        let r = o.rgba[24 * 64 + 32];
        assert!(r[3] >= 1.0, "{:?}: a crack at the fan's centre", o.hider);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn sub_pixel_primitives() {
    // The 69 451-triangle bunny and the teapot in 32×24 pixels: most triangles and
    // all final patch pieces are far below a pixel.
    let bunny = r#"[[object]]
type = "mesh"
file = "scenes/data/stanford-bunny.obj"
material = "clay"
transform = [{ translate = [-2.0, 0.0, 0.0] }, { scale = [8.0, 8.0, 8.0] }]
"#;
    let s = scene(
        "width = 32\nheight = 24\nsamples = 16",
        "eye = [0.0, 2.0, 12.0]\nlook_at = [-0.5, 0.8, 0.0]\nfov_y = 30.0",
        &format!("{bunny}{TEAPOT}"),
    );
    all_hiders("sub-pixel primitives", &s, 30.0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn huge_triangles_through_the_near_plane_and_behind_the_eye() {
    // One triangle 2e6 across with the eye over its middle: two vertices behind
    // the eye, one far ahead; and one crossing the near plane at a slant in front of
    // the teapot.
    let ground = polygon(
        "red",
        &[[-1e6, 0.0, 1e6], [1e6, 0.0, 1e6], [0.0, 0.0, -1e6]],
    );
    let slant = polygon(
        "green",
        &[[-3.0, 1.0, 8.0], [-0.5, 1.5, 5.0], [-2.0, 3.0, 9.5]],
    );
    let s = scene(
        IMAGE,
        "eye = [0.0, 2.0, 9.0]\nlook_at = [0.0, 1.3, 0.0]\nfov_y = 50.0\nnear = 0.1\nfar = 1e7",
        &format!("{ground}{slant}{TEAPOT}"),
    );
    all_hiders("huge triangles", &s, 30.0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn patches_with_coincident_control_points_seen_down_their_pole() {
    // The lid's top patches collapse a row of control points to the knob's pole;
    // the eye looks straight down it (and, second, up the bottom's pole).
    for (what, eye, up) in [
        ("lid pole from above", "[0.0, 8.0, 0.0]", "[0.0, 0.0, -1.0]"),
        (
            "bottom pole from below",
            "[0.0, -8.0, 0.0]",
            "[0.0, 0.0, 1.0]",
        ),
    ] {
        let s = scene(
            IMAGE,
            &format!("eye = {eye}\nlook_at = [0.0, 0.0, 0.0]\nup = {up}\nfov_y = 40.0"),
            &format!("{TEAPOT}two_sided = true\n"),
        );
        all_hiders(what, &s, 30.0);
    }
}
