//! OBJ + MTL textures (surface detail): an OBJ object that takes its MTL materials
//! renders map_Kd as its colour, map_bump / bump (with -bm) as a bump height and
//! map_d as its opacity, with the images found relative to the MTL file — and an
//! image that cannot be read is an error at its MTL line.

mod common;

use std::path::Path;

use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

/// A 2 × 2 quad in z = 0 with texture coordinates (0, 0) … (1, 1), the material
/// `m` of `q.mtl`, in folder `dir/obj` (the scene in `dir`).
fn quad_obj(dir: &Path, mtl: &str) {
    let sub = dir.join("obj");
    std::fs::create_dir_all(sub.join("maps")).unwrap();
    common::write(
        &sub,
        "q.obj",
        "mtllib q.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl m\nf 1/1/1 2/2/1 3/3/1 4/4/1\n",
    );
    common::write(&sub, "q.mtl", mtl);
}

/// The quad filling the frame (orthographic-like), lit by `light`, in `hider`.
fn scene(dir: &Path, light: &str, hider: &str) -> Scene {
    let text = format!(
        r#"[image]
width = 64
height = 64
samples = 4
background = [0.0, 0.0, 1.0]
[render]
hider = "{hider}"
[camera]
eye = [0.0, 0.0, 20.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 4.0
{light}
[[object]]
type = "mesh"
file = "obj/q.obj"
"#
    );
    Scene::from_toml_str(&dir.join("s.toml"), &text).unwrap()
}

const AMBIENT: &str = "[[light]]\ntype = \"ambient\"\nintensity = 1.0\n";

fn pixels(s: &Scene) -> Vec<[f32; 4]> {
    let mut sink = MemorySink::default();
    render(s, &RenderOptions::default(), &mut sink).unwrap();
    sink.rgba
}

/// Left half one value, right half another (a w × 1 image).
fn halves(path: &Path, left: [u8; 4], right: [u8; 4]) {
    image::RgbaImage::from_fn(8, 2, |x, _| image::Rgba(if x < 4 { left } else { right }))
        .save(path)
        .unwrap();
}

fn srgb_to_linear(v: u8) -> f32 {
    let v = f32::from(v) / 255.0;
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

#[test]
fn map_kd_colours_the_object_from_the_mtl_folder() {
    for hider in ["scanline", "reyes", "reference"] {
        let dir = tempfile::tempdir().unwrap();
        quad_obj(
            dir.path(),
            "newmtl m\nKd 1 1 1\nmap_Kd -clamp on maps/c.png\n",
        );
        halves(
            &dir.path().join("obj/maps/c.png"),
            [200, 30, 30, 255],
            [40, 180, 60, 255],
        );
        let px = pixels(&scene(dir.path(), AMBIENT, hider));
        // Interior pixels of each half (away from the filter's reach of the seam).
        let (l, r) = (px[32 * 64 + 10], px[32 * 64 + 53]);
        let want_l = [200, 30, 30].map(srgb_to_linear);
        let want_r = [40, 180, 60].map(srgb_to_linear);
        for c in 0..3 {
            assert!((l[c] - want_l[c]).abs() < 2e-3, "{hider} left {l:?}");
            assert!((r[c] - want_r[c]).abs() < 2e-3, "{hider} right {r:?}");
        }
        assert_eq!(l[3], 1.0);
    }
}

#[test]
fn map_d_alpha_makes_the_left_half_transparent() {
    let dir = tempfile::tempdir().unwrap();
    quad_obj(dir.path(), "newmtl m\nKd 1 1 1\nmap_d maps/a.png\n");
    // RGBA: read for its alpha.
    halves(
        &dir.path().join("obj/maps/a.png"),
        [255, 255, 255, 0],
        [255, 255, 255, 255],
    );
    let px = pixels(&scene(dir.path(), AMBIENT, "reyes"));
    let (l, r) = (px[32 * 64 + 20], px[32 * 64 + 44]);
    assert!(
        l[3] < 0.01 && l[2] > 0.99,
        "left sees the blue background: {l:?}"
    );
    assert!(
        r[3] > 0.99 && (r[2] - 1.0).abs() < 1e-3,
        "right is opaque white: {r:?}"
    );
}

/// MTL `d` (dissolve) is the material's opacity, `Tr` its complement, and map_d
/// multiplies it: the ambient-lit white quad over the blue background composites as
/// d · white + (1 − d) · blue, in every hider.
#[test]
fn mtl_dissolve_is_the_opacity() {
    for (mtl, d) in [
        ("newmtl m\nKd 1 1 1\nd 0.25\n", 0.25f32),
        ("newmtl m\nKd 1 1 1\nTr 0.25\n", 0.75),
        ("newmtl m\nKd 1 1 1\nd 0.5\nmap_d maps/a.png\n", 0.5),
        ("newmtl m\nKd 1 1 1\n", 1.0),
    ] {
        for hider in ["scanline", "reyes", "reference"] {
            let dir = tempfile::tempdir().unwrap();
            quad_obj(dir.path(), mtl);
            halves(
                &dir.path().join("obj/maps/a.png"),
                [255, 255, 255, 255],
                [255, 255, 255, 255],
            );
            let px = pixels(&scene(dir.path(), AMBIENT, hider));
            let p = px[32 * 64 + 32];
            let want = [d, d, 1.0];
            for c in 0..3 {
                assert!(
                    (p[c] - want[c]).abs() < 2e-3,
                    "{hider} {mtl:?}: {p:?} vs {want:?}"
                );
            }
        }
    }
}

/// A height ramp along s under a light from straight above: Blinn's normal of the
/// plane (Eq. 16.23) is N' ∝ Pu × Pv + Fu (N̂ × Pv), with Pu = 2 x̂, Pv = 2 ŷ and
/// Fu = bm (the ramp rises by 1 over s ∈ [0, 1]), so the diffuse term is
/// 2 / √(4 + bm²). Without the map, 1.
#[test]
fn map_bump_with_bm_tilts_the_normal_as_blinn_says() {
    let dir = tempfile::tempdir().unwrap();
    let bm = 1.5f32;
    quad_obj(
        dir.path(),
        &format!("newmtl m\nKd 1 1 1\nbump -bm {bm} -clamp on maps/h.png\n"),
    );
    image::GrayImage::from_fn(256, 4, |x, _| image::Luma([x as u8]))
        .save(dir.path().join("obj/maps/h.png"))
        .unwrap();
    let light = "[[light]]\ntype = \"distant\"\ndirection = [0.0, 0.0, -1.0]\nintensity = 1.0\n";
    for hider in ["scanline", "reyes"] {
        let px = pixels(&scene(dir.path(), light, hider));
        // The ramp is 0..255 over 256 texels: a slope of 255/256 per unit s.
        let fu = bm * 255.0 / 256.0;
        let want = 2.0 / (4.0 + fu * fu).sqrt();
        for x in [16, 32, 48] {
            let v = px[32 * 64 + x][0];
            assert!(
                (v - want).abs() < 2.0 / 255.0,
                "{hider} x {x}: {v} vs {want}"
            );
        }
    }
}

#[test]
fn an_unreadable_map_is_an_error_at_its_mtl_line() {
    let dir = tempfile::tempdir().unwrap();
    quad_obj(dir.path(), "newmtl m\nKd 1 1 1\n\nmap_Kd maps/gone.png\n");
    let text = "[camera]\neye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\n[[object]]\ntype = \"mesh\"\nfile = \"obj/q.obj\"\n";
    let e = Scene::from_toml_str(&dir.path().join("s.toml"), text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("q.mtl:4:") && e.contains("gone.png"), "{e}");
    // A corrupt one too.
    std::fs::write(dir.path().join("obj/maps/gone.png"), b"not a png").unwrap();
    let e = Scene::from_toml_str(&dir.path().join("s.toml"), text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("q.mtl:4:"), "{e}");
}
