//! Issue 14, acceptances 1 and 5: shadows. A sphere over a plane lit by a spot
//! light (scenes/shadow-sphere.toml): the percentage-closer-filtered shadow-map
//! render agrees with the ray-traced render outside a 2-pixel band around the
//! ray-traced shadow's edge, in the scan-line and Reyes hiders; no shadow acne on
//! the sphere; a scene without shadowing lights builds no map and no BVH.

mod common;

use glam::Vec3;
use scanrender::scene::HiderKind;
use scanrender::shading::Material;
use scanrender::sink::MemorySink;
use scanrender::stats::Stats;
use scanrender::{render, RenderOptions, Scene};

/// scenes/shadow-sphere.toml with the key light's `shadows` set to `value`, loaded
/// from a copy (its data path made absolute).
fn scene(dir: &std::path::Path, value: &str) -> Scene {
    let text = std::fs::read_to_string(common::root().join("scenes/shadow-sphere.toml")).unwrap();
    assert!(text.contains("\nshadows = true\n"));
    let data = common::root().join("scenes/data/");
    let text = text
        .replace("\nshadows = true\n", &format!("\nshadows = {value}\n"))
        .replace("\"data/", &format!("\"{}", data.display()));
    let path = common::write(dir, "shadow-sphere.toml", &text);
    Scene::load(&path).unwrap()
}

/// The image of `s` as 8-bit sRGB (what a PNG of it holds), and its stats.
fn image(s: &Scene) -> (Vec<[u8; 3]>, Stats) {
    let mut sink = MemorySink::default();
    let stats = render(s, &RenderOptions::default(), &mut sink).unwrap();
    let enc = |c: f32| {
        let c = c.clamp(0.0, 1.0);
        let v = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (v * 255.0).round() as u8
    };
    let px = sink
        .rgba
        .iter()
        .map(|p| [enc(p[0]), enc(p[1]), enc(p[2])])
        .collect();
    (px, stats)
}

/// Pixels within `r` pixels (Chebyshev) of a pixel where `set` changes between
/// neighbours.
fn band(set: &[bool], w: usize, h: usize, r: i64) -> Vec<bool> {
    let mut edge = vec![false; set.len()];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if (x + 1 < w && set[i] != set[i + 1]) || (y + 1 < h && set[i] != set[i + w]) {
                edge[i] = true;
                if x + 1 < w {
                    edge[i + 1] = true;
                }
                if y + 1 < h {
                    edge[i + w] = true;
                }
            }
        }
    }
    let mut out = vec![false; set.len()];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if !edge[(y * w as i64 + x) as usize] {
                continue;
            }
            for dy in -r..=r {
                for dx in -r..=r {
                    let (u, v) = (x + dx, y + dy);
                    if u >= 0 && v >= 0 && u < w as i64 && v < h as i64 {
                        out[(v * w as i64 + u) as usize] = true;
                    }
                }
            }
        }
    }
    out
}

fn diff(a: [u8; 3], b: [u8; 3]) -> i32 {
    (0..3)
        .map(|k| (i32::from(a[k]) - i32::from(b[k])).abs())
        .max()
        .unwrap()
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn shadow_map_agrees_with_ray_traced_shadows_without_acne() {
    let dir = tempfile::tempdir().unwrap();
    for hider in [HiderKind::Scanline, HiderKind::Reyes] {
        let with = |v: &str| {
            let mut s = scene(dir.path(), v);
            s.render.hider = hider;
            s
        };
        let (pcf, st) = image(&with("true"));
        assert_eq!(st.shadows.maps, 1);
        assert_eq!(st.shadows.bvh_triangles, 0);
        let (ray, st) = image(&with("\"raytraced\""));
        assert_eq!(st.shadows.maps, 0);
        assert!(st.shadows.rays > 0 && st.shadows.bvh_triangles > 0);
        let unshadowed = with("false");
        let (none, _) = image(&unshadowed);
        // The sphere's pixels: a copy with the ball white, the ground black, unlit.
        let mut m = unshadowed.clone();
        m.lights.clear();
        for mat in &mut m.materials {
            let mut c = Material::from_library("mask", "constant", &[]).unwrap();
            c.color = if mat.name == "ball" {
                Vec3::ONE
            } else {
                Vec3::ZERO
            };
            *mat = c;
        }
        let (mask, _) = image(&m);
        let (w, h) = (
            unshadowed.image.width as usize,
            unshadowed.image.height as usize,
        );

        // The ray-traced shadow: where it is darker than the unshadowed render.
        let shadowed: Vec<bool> = ray
            .iter()
            .zip(&none)
            .map(|(r, n)| diff(*r, *n) > 2)
            .collect();
        let near_edge = band(&shadowed, w, h, 2);
        let (mut agree, mut total, mut worst) = (0usize, 0usize, 0);
        // The same inside the ray-traced shadow alone (most pixels are lit).
        let (mut agree_in, mut total_in) = (0usize, 0usize);
        for i in 0..w * h {
            if near_edge[i] {
                continue;
            }
            total += 1;
            let d = diff(pcf[i], ray[i]);
            worst = worst.max(d);
            if d <= 2 {
                agree += 1;
            }
            if shadowed[i] {
                total_in += 1;
                agree_in += usize::from(d <= 2);
            }
        }
        let share = agree as f64 / total as f64;
        let in_shadow = shadowed.iter().filter(|&&s| s).count();
        eprintln!("{hider:?}: inside the ray-traced shadow: {agree_in} of {total_in} pixels agree");
        assert!(agree_in as f64 >= 0.995 * total_in as f64);
        eprintln!(
            "{hider:?}: shadow map vs ray-traced: {:.3} % of {total} pixels outside the 2-pixel edge band within 2/255 (worst {worst}/255); ray-traced shadow {in_shadow} pixels",
            100.0 * share
        );
        assert!(
            in_shadow > 1000,
            "the sphere casts a shadow ({in_shadow} px)"
        );
        assert!(share >= 0.995, "{hider:?}: {:.3} %", 100.0 * share);

        // No acne: on the sphere (its interior pixels), never darker than unshadowed
        // by more than 2/255.
        let ball: Vec<bool> = mask.iter().map(|p| p[0] == 255).collect();
        let rim = band(&ball, w, h, 1);
        let (mut n, mut darkest) = (0, 0);
        for i in 0..w * h {
            if ball[i] && !rim[i] {
                n += 1;
                let d = (0..3)
                    .map(|k| i32::from(none[i][k]) - i32::from(pcf[i][k]))
                    .max()
                    .unwrap();
                darkest = darkest.max(d);
                if d > 2 {
                    eprintln!(
                        "  ({}, {}): none {:?} pcf {:?} ray {:?}",
                        i % w,
                        i / w,
                        none[i],
                        pcf[i],
                        ray[i]
                    );
                }
            }
        }
        eprintln!("{hider:?}: sphere ({n} px): at most {darkest}/255 darker than unshadowed");
        assert!(n > 2000);
        assert!(darkest <= 2, "{hider:?}: acne: {darkest}/255 darker");
    }
}

#[test]
fn a_scene_without_shadowing_lights_builds_no_map_and_no_bvh() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = scene(dir.path(), "false");
    s.image.width = 64;
    s.image.height = 48;
    s.image.samples = 1;
    for hider in [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes] {
        s.render.hider = hider;
        let (_, st) = image(&s);
        assert_eq!(st.shadows, Default::default(), "{hider:?}");
    }
}

#[test]
fn a_shadowing_light_that_reaches_nothing_builds_nothing() {
    // The spot turned away from everything: no point is lit, no map is built.
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "true");
    let text = std::fs::read_to_string(dir.path().join("shadow-sphere.toml"))
        .unwrap()
        .replace(
            "direction = [-2.0, -6.0, -1.5]",
            "direction = [2.0, 6.0, 1.5]",
        );
    let path = common::write(dir.path(), "away.toml", &text);
    let mut s = Scene::load(&path).unwrap();
    s.image.samples = 1;
    s.image.width = 64;
    s.image.height = 48;
    let (_, st) = image(&s);
    assert_eq!(st.shadows.maps, 0);
}
