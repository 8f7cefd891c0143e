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

/// The teapot with an opaque wall in front of most of it (all but the spout).
pub fn walled_teapot() -> Scene {
    let mut s = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    s.render.hider = HiderKind::Reyes;
    s.materials.push(Material {
        shader: Shader::Matte,
        color: Vec3::new(0.3, 0.6, 0.3),
        ..Material::default_named("wall")
    });
    let (z, x0, x1, y0, y1) = (3.5, -5.0, 2.0, -1.0, 4.5);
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
    // The wall's own micropolygons are shaded either way; compare the teapot's.
    let mut wall_only = on.clone();
    wall_only.objects.remove(0);
    let (_, sw) = run(&wall_only);
    let teapot_on = sa.reyes_upolys_shaded - sw.reyes_upolys_shaded;
    let teapot_off = sb.reyes_upolys_shaded - sw.reyes_upolys_shaded;
    let drop = 1.0 - teapot_on as f64 / teapot_off as f64;
    eprintln!(
        "shaded micropolygons: {} with culling, {} without (teapot {teapot_on} vs {teapot_off}, −{:.1} %; total −{:.1} %)",
        sa.reyes_upolys_shaded,
        sb.reyes_upolys_shaded,
        100.0 * drop,
        100.0 * (1.0 - sa.reyes_upolys_shaded as f64 / sb.reyes_upolys_shaded as f64)
    );
    assert!(
        drop >= 0.8,
        "teapot shading dropped only {:.1} %",
        100.0 * drop
    );
}
