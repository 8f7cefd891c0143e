//! Reyes: the image is bit-identical for any bucket size, strip height and thread
//! count (acceptance 3), including partially transparent surfaces.

mod common;

use glam::Vec3;
use scanrender::geometry::mesh::TriangleMesh;
use scanrender::scene::{HiderKind, Object, Shape};
use scanrender::shading::Material;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

fn scene() -> Scene {
    let mut s = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    s.image.width = 83;
    s.image.height = 61;
    s.image.samples = 4;
    s.render.hider = HiderKind::Reyes;
    // A half-transparent quad (two triangles) across the teapot.
    s.materials.push(
        Material::default_named("glass")
            .with_opacity(0.5)
            .with_color(Vec3::new(0.2, 0.4, 1.0)),
    );
    let mesh = TriangleMesh {
        positions: vec![
            Vec3::new(-2.5, 0.5, 2.0),
            Vec3::new(1.0, 0.5, 2.5),
            Vec3::new(1.0, 2.5, 2.5),
            Vec3::new(-2.5, 2.5, 2.0),
        ],
        normals: None,
        uvs: None,
        indices: vec![[0, 1, 2], [0, 2, 3]],
        colors: None,
        opacities: None,
    };
    s.objects.push(Object {
        name: "glass".into(),
        shape: Shape::Mesh(mesh),
        material: s.materials.len() - 1,
        two_sided: true,
        shading_rate: None,
        transform: glam::Mat4::IDENTITY,
        parametric: Default::default(),
    });
    s
}

fn bits(scene: &Scene, threads: usize) -> Vec<u32> {
    let mut sink = MemorySink::default();
    render(
        scene,
        &RenderOptions {
            threads,
            crop: None,
        },
        &mut sink,
    )
    .unwrap();
    sink.rgba
        .iter()
        .flatten()
        .chain(&sink.z)
        .map(|v| v.to_bits())
        .collect()
}

/// Asserts that `base` renders bit-identically with each (threads, strip height,
/// bucket size) of `runs` as with one thread and the scene's settings.
fn same_bits_for(base: &Scene, runs: &[(usize, u32, u32)]) {
    let want = bits(base, 1);
    assert!(want.iter().any(|&b| b != want[0]), "image is not blank");
    for &(threads, strip, bucket) in runs {
        let mut s = base.clone();
        s.render.strip_height = strip;
        s.render.bucket_size = Some(bucket);
        assert!(
            bits(&s, threads) == want,
            "threads {threads}, strip {strip}, bucket {bucket} changed the image"
        );
    }
}

#[test]
fn bucket_size_strips_and_threads_do_not_change_a_bit() {
    same_bits_for(
        &scene(),
        &[(2, 16, 16), (1, 16, 8), (2, 64, 64), (2, 8, 64), (1, 5, 3)],
    );
}

#[test]
fn the_reyes_default_bucket_size_changes_no_bit() {
    // Unset in the scene: the Reyes hider's own default, which must render the
    // same bits as explicit buckets (one covering the image, and small ones).
    let mut base = scene();
    base.image.width = 150;
    base.image.height = 90;
    assert_eq!(base.render.bucket_size, None);
    assert_eq!(base.render.bucket(), scanrender::scene::REYES_BUCKET_SIZE);
    same_bits_for(&base, &[(2, 64, 16), (1, 90, 150), (2, 16, 7)]);
}

#[test]
fn occlusion_culling_does_not_change_a_bit() {
    let base = scene();
    let want = bits(&base, 2);
    let mut s = base.clone();
    s.render.occlusion_culling = false;
    assert!(bits(&s, 2) == want);
}

#[test]
fn one_sided_surfaces_skip_back_faces_without_changing_a_bit() {
    // Sides 1: back-facing micropolygons are never sampled, so their vertices are not
    // shaded either; the image is still independent of threads, buckets and strips.
    let mut base = scene();
    for o in &mut base.objects {
        o.two_sided = false;
    }
    same_bits_for(&base, &[(2, 16, 16), (1, 5, 3), (2, 64, 8)]);
    let shaded = |s: &Scene| {
        let mut sink = MemorySink::default();
        render(s, &RenderOptions::default(), &mut sink)
            .unwrap()
            .points_shaded
    };
    let mut two = base.clone();
    for o in &mut two.objects {
        o.two_sided = true;
    }
    assert!(shaded(&base) < shaded(&two));
}

/// True displacement (surface detail): scenes/displaced-teapot.toml (noise along N)
/// is bit-identical for any bucket size, strip height and thread count (grids that
/// cross strips are diced and displaced in each).
#[test]
fn displaced_surfaces_do_not_change_a_bit() {
    let mut base = Scene::load(&common::root().join("scenes/displaced-teapot.toml")).unwrap();
    base.image.width = 83;
    base.image.height = 61;
    base.image.samples = 4;
    assert!(base.materials[0].displacement.is_some());
    same_bits_for(&base, &[(2, 16, 16), (1, 5, 3), (2, 64, 8)]);
}
