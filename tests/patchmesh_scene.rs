//! `patchmesh` objects: an nu×nv control grid in any basis becomes its patches.

mod common;

use scanrender::scene::Shape;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

#[test]
fn bspline_patch_mesh_scene_loads_and_renders() {
    let scene = Scene::load(&common::root().join("scenes/patchmesh.toml")).unwrap();
    let Shape::Patches(p) = &scene.objects[0].shape else {
        panic!("patches")
    };
    assert_eq!(p.len(), 16, "7×7 nonperiodic B-spline: 4×4 patches");
    let mut s = scene.clone();
    s.image.width = 64;
    s.image.height = 48;
    s.image.samples = 4;
    let mut sink = MemorySink::default();
    render(&s, &RenderOptions::default(), &mut sink).unwrap();
    let covered = sink.rgba.iter().filter(|p| p[3] == 1.0).count();
    assert!(
        covered > 500,
        "the surface fills much of the frame ({covered} px)"
    );
    assert!(sink.rgba.iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn patch_mesh_point_count_is_checked() {
    let text = std::fs::read_to_string(common::root().join("scenes/patchmesh.toml")).unwrap();
    let bad = text.replace("nu = 7", "nu = 6");
    let e = Scene::from_toml_str(std::path::Path::new("pm.toml"), &bad)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("pm.toml:") && e.contains("nu × nv = 42 points, got 49"),
        "{e}"
    );
}
