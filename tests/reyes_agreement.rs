//! Reyes acceptance 5 and 6 (release only): agreement with the triangle hiders, and
//! occlusion culling that saves shading without changing a bit.

mod common;

use glam::Vec3;
use scanrender::geometry::mesh::TriangleMesh;
use scanrender::scene::{HiderKind, Object, Shape};
use scanrender::shading::{Material, Shader};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

fn run(scene: &Scene) -> (MemorySink, Stats) {
    let mut sink = MemorySink::default();
    let st = render(scene, &RenderOptions::default(), &mut sink).unwrap();
    (sink, st)
}

fn with(mut s: Scene, hider: HiderKind) -> Scene {
    s.render.hider = hider;
    s
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn bunny_matches_reference_and_teapot_matches_scanline() {
    let mut bunny = Scene::load(&common::root().join("scenes/bunny.toml")).unwrap();
    bunny.image.width = 512;
    bunny.image.height = 512;
    bunny.image.samples = 64;
    let a = run(&with(bunny.clone(), HiderKind::Reyes)).0;
    let b = run(&with(bunny, HiderKind::Reference)).0;
    let p = common::psnr_srgb(&a.rgba, &b.rgba);
    eprintln!("bunny reyes vs reference (512², 64 spp): {p:.2} dB");
    assert!(p >= 40.0, "bunny reyes vs reference: {p:.2} dB");

    let mut tea = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    tea.image.width = 400;
    tea.image.height = 300;
    tea.image.samples = 64;
    let a = run(&with(tea.clone(), HiderKind::Reyes)).0;
    let b = run(&with(tea, HiderKind::Scanline)).0;
    let p = common::psnr_srgb(&a.rgba, &b.rgba);
    eprintln!("teapot reyes vs scanline (400×300, 64 spp): {p:.2} dB");
    assert!(p >= 35.0, "teapot reyes vs scanline: {p:.2} dB");
}

/// The teapot behind an opaque wall that hides its body, rim, lid, handle and bottom;
/// only the spout (beyond the wall's right edge) stays in view. The wall is as small
/// as that allows: its sides are where rays from the eye through the extremes of
/// those parts meet the plane z = 3.5 (handle x −1.845, body x 1.254, bottom
/// y 1.419, lid knob y 3.890), plus ≈ 0.05.
pub fn walled_teapot() -> Scene {
    let mut s = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    s.render.hider = HiderKind::Reyes;
    s.materials.push(Material {
        shader: Shader::Matte,
        color: Vec3::new(0.3, 0.6, 0.3),
        ..Material::default_named("wall")
    });
    let (z, x0, x1, y0, y1) = (3.5, -1.9, 1.3, 1.38, 3.93);
    s.objects.push(Object {
        name: "wall".into(),
        shape: Shape::Mesh(TriangleMesh {
            positions: vec![
                Vec3::new(x0, y0, z),
                Vec3::new(x1, y0, z),
                Vec3::new(x1, y1, z),
                Vec3::new(x0, y1, z),
            ],
            normals: None,
            uvs: None,
            indices: vec![[0, 1, 2], [0, 2, 3]],
        }),
        material: s.materials.len() - 1,
        two_sided: true,
        shading_rate: None,
    });
    s
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn occlusion_culling_skips_hidden_grids_without_changing_the_image() {
    let on = walled_teapot();
    let mut off = on.clone();
    off.render.occlusion_culling = false;
    let (a, sa) = run(&on);
    let (b, sb) = run(&off);
    assert!(a.rgba == b.rgba && a.z == b.z, "culling changed the image");
    let mut wall_only = on.clone();
    wall_only.objects.remove(0);
    let (_, sw) = run(&wall_only);
    let (total_on, total_off, wall) = (
        sa.reyes_upolys_shaded,
        sb.reyes_upolys_shaded,
        sw.reyes_upolys_shaded,
    );
    let teapot_on = total_on - wall;
    let teapot_off = total_off - wall;
    let drop = |on: u64, off: u64| 1.0 - on as f64 / off as f64;
    eprintln!(
        "shaded micropolygons: {total_on} with culling, {total_off} without (−{:.1} %); \
         wall {wall}; teapot {teapot_on} vs {teapot_off} (−{:.1} %); \
         at most −{:.1} % in total, the wall being shaded either way",
        100.0 * drop(total_on, total_off),
        100.0 * drop(teapot_on, teapot_off),
        100.0 * teapot_off as f64 / total_off as f64,
    );
    // What culling can save is the hidden part of the teapot. Everything hidden is
    // skipped, so the teapot's own shading drops by the hidden fraction of it.
    assert!(
        drop(teapot_on, teapot_off) >= 0.8,
        "teapot shading dropped only {:.1} %",
        100.0 * drop(teapot_on, teapot_off)
    );
    // The scene total drops by at most teapot_off / (wall + teapot_off): the wall's
    // micropolygons are shaded either way, and a wall must cover the teapot's
    // silhouette to hide it, while all of the teapot's surfaces (front, back, inside
    // of the rim) come to only ≈ 1.8× the wall's micropolygons (252 k wall, 446 k
    // teapot). A −80 % total would need the wall at ≤ ¼ of the teapot's count; here
    // the bound is 64 % and the measured drop 60 %. This guards the measured value.
    assert!(
        drop(total_on, total_off) >= 0.55,
        "total shading dropped only {:.1} %",
        100.0 * drop(total_on, total_off)
    );
}
