//! Per-object shading rates (RenderMan `Attribute "ShadingRate"`): the `[[object]]`
//! key, its inheritance from `[render] shading_rate`, the Reyes hider dicing each
//! object at its own rate, and the command line's global override.

mod common;

use common::*;
use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};
use std::path::Path;

fn run(scene: &Scene) -> (Vec<u32>, Stats) {
    let mut sink = MemorySink::default();
    let st = render(scene, &RenderOptions::default(), &mut sink).unwrap();
    let bits = sink
        .rgba
        .iter()
        .flatten()
        .chain(&sink.z)
        .map(|v| v.to_bits())
        .collect();
    (bits, st)
}

/// The teapot (object 0) in front of a matte wall (object 1, a planar quad) that
/// fills the background, small enough for debug builds.
fn scene() -> Scene {
    let mut s = Scene::load(&root().join("scenes/teapot-patches.toml")).unwrap();
    s.image.width = 96;
    s.image.height = 72;
    s.image.samples = 4;
    s.render.hider = HiderKind::Reyes;
    common::add_wall(&mut s, (-2.5, -5.0, 5.0, -2.0, 5.0), None);
    s
}

/// `scene` with just object `k`.
fn only(s: &Scene, k: usize) -> Scene {
    let mut s = s.clone();
    s.objects = vec![s.objects[k].clone()];
    s
}

#[test]
fn object_key_parses_and_inherits() {
    let dir = tempfile::tempdir().unwrap();
    // An OBJ with two materials becomes two objects; both carry the [[object]]'s
    // rate.
    write(
        dir.path(),
        "two.mtl",
        "newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n",
    );
    write(
        dir.path(),
        "two.obj",
        "mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
         usemtl red\nf 1 2 3\nusemtl blue\nf 2 4 3\n",
    );
    let text = square_scene(
        "shading_rate = 16\n\n\
         [[object]]\ntype = \"polygon\"\nvertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\n\n\
         [[object]]\ntype = \"mesh\"\nfile = \"two.obj\"\nshading_rate = 0.5\n\n\
         [render]\nhider = \"reyes\"\nshading_rate = 2.0\n",
    );
    let s = Scene::from_toml_str(&dir.path().join("scene.toml"), &text).unwrap();
    let own: Vec<Option<f32>> = s.objects.iter().map(|o| o.shading_rate).collect();
    assert_eq!(own, [Some(16.0), None, Some(0.5), Some(0.5)]);
    let used: Vec<f32> = s
        .objects
        .iter()
        .map(|o| o.shading_rate(&s.render))
        .collect();
    assert_eq!(used, [16.0, 2.0, 0.5, 0.5]);
}

#[test]
fn coarser_object_rate_shades_fewer_micropolygons() {
    // Culling off: then every grid is shaded wherever it is visible or not, and a
    // scene's count is the sum of its objects' counts, so each object's share can
    // be checked on its own.
    let mut fine = scene();
    fine.render.occlusion_culling = false;
    let mut coarse = fine.clone();
    coarse.objects[1].shading_rate = Some(16.0);
    let (_, sf) = run(&fine);
    let (_, sc) = run(&coarse);
    let shaded = |s: &Scene| run(s).1.reyes_upolys_shaded;
    let (teapot, wall_fine, wall_coarse) = (
        shaded(&only(&fine, 0)),
        shaded(&only(&fine, 1)),
        shaded(&only(&coarse, 1)),
    );
    eprintln!(
        "shaded micropolygons: teapot {teapot}; wall {wall_fine} at rate 1, {wall_coarse} at rate 16; \
         scene {} and {}",
        sf.reyes_upolys_shaded, sc.reyes_upolys_shaded
    );
    assert_eq!(sf.reyes_upolys_shaded, teapot + wall_fine);
    // The wall's rate changes the wall's micropolygons only.
    assert_eq!(sc.reyes_upolys_shaded, teapot + wall_coarse);
    // 16 times the area per micropolygon: far fewer of them (not quite 1/16, as
    // micropolygons reaching two strips count in both).
    assert!(
        wall_coarse * 8 <= wall_fine,
        "wall at rate 16: {wall_coarse} micropolygons, at rate 1: {wall_fine}"
    );
    assert!(sc.reyes_grids < sf.reyes_grids);
}

#[test]
fn inheriting_and_an_equal_explicit_rate_give_the_same_bits() {
    let inherit = scene();
    let (want, _) = run(&inherit);
    let mut explicit = inherit.clone();
    for o in &mut explicit.objects {
        o.shading_rate = Some(inherit.render.shading_rate);
    }
    assert!(
        run(&explicit).0 == want,
        "explicit rate 1 changed the image"
    );
    // The same with a different rate: [render] 4 inherited, or each object at 4.
    let mut inherit4 = inherit.clone();
    inherit4.render.shading_rate = 4.0;
    let mut explicit4 = inherit.clone();
    for o in &mut explicit4.objects {
        o.shading_rate = Some(4.0);
    }
    let (bits4, _) = run(&inherit4);
    assert!(bits4 != want, "rate 4 should dice differently from rate 1");
    assert!(
        run(&explicit4).0 == bits4,
        "explicit rate 4 changed the image"
    );
}

#[test]
fn per_object_rates_do_not_depend_on_threads_strips_or_buckets() {
    let mut base = scene();
    base.objects[0].shading_rate = Some(0.5);
    base.objects[1].shading_rate = Some(9.0);
    let want = {
        let mut sink = MemorySink::default();
        render(
            &base,
            &RenderOptions {
                threads: 1,
                crop: None,
            },
            &mut sink,
        )
        .unwrap();
        sink
    };
    for (threads, strip, bucket) in [(2, 16, 16), (1, 5, 3), (2, 64, 8)] {
        let mut s = base.clone();
        s.render.strip_height = strip;
        s.render.bucket_size = Some(bucket);
        let mut sink = MemorySink::default();
        render(
            &s,
            &RenderOptions {
                threads,
                crop: None,
            },
            &mut sink,
        )
        .unwrap();
        assert!(
            sink.rgba == want.rgba && sink.z == want.z,
            "threads {threads}, strip {strip}, bucket {bucket} changed the image"
        );
    }
}

/// `scanrender render` of `scene_text` with `--stats`: the "upolys shaded" count.
fn cli_upolys_shaded(dir: &Path, scene_text: &str, extra: &[&str]) -> u64 {
    let scene = write(dir, "scene.toml", scene_text);
    let out = dir.join("out.png");
    let mut args = vec!["--quiet", "--stats"];
    args.extend_from_slice(extra);
    let o = render_cli(&scene, &out, &args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    stderr
        .lines()
        .find_map(|l| l.trim().strip_prefix("upolys shaded"))
        .unwrap_or_else(|| panic!("no upolys count in: {stderr}"))
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn command_line_rate_overrides_object_rates() {
    let dir = tempfile::tempdir().unwrap();
    let reyes = "\n[render]\nhider = \"reyes\"\n";
    let plain = square_scene(reyes);
    let own = square_scene(&format!("shading_rate = 16.0\n{reyes}"));
    let n_plain = cli_upolys_shaded(dir.path(), &plain, &[]);
    let n_own = cli_upolys_shaded(dir.path(), &own, &[]);
    assert!(
        n_own < n_plain,
        "object rate 16: {n_own}, inherited 1: {n_plain}"
    );
    // --shading-rate is global: it replaces the object's own rate as well.
    let n_plain_2 = cli_upolys_shaded(dir.path(), &plain, &["--shading-rate", "2"]);
    let n_own_2 = cli_upolys_shaded(dir.path(), &own, &["--shading-rate", "2"]);
    assert_eq!(n_own_2, n_plain_2);
    assert!(n_own < n_plain_2 && n_plain_2 < n_plain);
}
