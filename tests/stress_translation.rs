//! Numerical stress: the whole scene and its camera translated far from the
//! origin (1e3, 1e5 and 1e7 units along (1, 1, 1)). Up to 1e5 the image equals the
//! untranslated one within 1/255 per channel in every hider; what 1e7 does is
//! printed and documented (docs/benchmarks.md, "Numerical stress"): geometry is
//! carried relative to the eye in f64 on the way to the screen, so visibility is
//! unchanged; shading runs in f32 world space, where 1e7 leaves one unit of
//! resolution.
//!
//! The scene's own numbers are chosen exactly representable at every offset
//! (integers for the camera and the light; the offset is an exact f32), so what is
//! measured is the renderer, not the parsing of the input.

mod common;

use common::stress::*;
use scanrender::Scene;

fn scene(d: f64) -> Scene {
    let root = common::root();
    let t = format!("{d:?}");
    let text = format!(
        r#"[image]
width = 160
height = 120
samples = 16
[render]
flatness = 0.5
[camera]
eye = [{e0}, {e1}, {e2}]
look_at = [{l0}, {l1}, {l2}]
fov_y = 35.0
near = 0.5
far = 100.0
[[light]]
type = "ambient"
intensity = 0.08
[[light]]
type = "distant"
direction = [-0.4, -1.0, -0.6]
intensity = 0.7
[[light]]
type = "point"
position = [{p0}, {p1}, {p2}]
intensity = 0.5
[[material]]
name = "porcelain"
shader = "plastic"
color = [0.9, 0.5, 0.3]
ks = 0.5
roughness = 0.2
[[material]]
name = "clay"
shader = "matte"
color = [0.5, 0.6, 0.8]
[[object]]
type = "patches"
file = "{teapot}"
material = "porcelain"
transform = [{{ translate = [{t}, {t}, {t}] }}, {{ rotate = [-90.0, 1.0, 0.0, 0.0] }}]
[[object]]
type = "mesh"
file = "{bunny}"
material = "clay"
transform = [{{ translate = [{t}, {t}, {t}] }}, {{ translate = [-3.0, 0.0, 1.0] }}, {{ scale = [0.2, 0.2, 0.2] }}]
[[object]]
type = "polygon"
material = "clay"
vertices = [[{a}, {t}, {b}], [{b}, {t}, {b}], [{b}, {t}, {a}], [{a}, {t}, {a}]]
"#,
        e0 = d,
        e1 = d + 5.0,
        e2 = d + 9.0,
        l0 = d,
        l1 = d + 1.0,
        l2 = d,
        p0 = d + 4.0,
        p1 = d + 8.0,
        p2 = d + 6.0,
        a = d - 8.0,
        b = d + 8.0,
        teapot = root.join("scenes/data/teapot").display(),
        bunny = root.join("scenes/data/bunny-lowres.obj").display(),
    );
    Scene::from_toml_str(&root.join("t.toml"), &text).unwrap()
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn translated_scenes_render_the_same_image() {
    let base: Vec<Out> = HIDERS
        .iter()
        .map(|&h| render_with(&scene(0.0), h))
        .collect();
    for o in &base {
        check_finite("untranslated", o);
    }
    for d in [1e3, 1e5, 1e7] {
        let s = scene(d);
        for (h, b) in HIDERS.iter().zip(&base) {
            let o = render_with(&s, *h);
            check_finite(&format!("translated by {d:e}"), &o);
            let diff = max_diff(&o, b);
            let p = psnr(&o, b);
            eprintln!(
                "translated by {d:e}, {h:?}: max channel difference {:.5} ({:.2}/255), PSNR {p:.2} dB against the untranslated image",
                diff,
                diff * 255.0
            );
            if d <= 1e5 {
                assert!(
                    diff <= 1.0 / 255.0,
                    "{h:?} at {d:e}: max difference {diff} > 1/255"
                );
            }
        }
    }
}
