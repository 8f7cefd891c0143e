//! Whole-scene tests of the scan-line hider: coherence never changes the image,
//! threads and strips never change it, the clipped-cube case of Foley Fig. 15.40(c),
//! and perspective-correct texture coordinates against the reference hider.

use std::path::Path;

use scanrender::film::Rect;
use scanrender::hider::{reference, scanline};
use scanrender::sampler::SamplePattern;
use scanrender::scene::HiderKind;
use scanrender::screen::{PrimTable, WorldTriangles};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

fn run(scene: &Scene, threads: usize) -> (MemorySink, Stats) {
    let mut sink = MemorySink::default();
    let st = render(
        scene,
        &RenderOptions {
            threads,
            crop: None,
        },
        &mut sink,
    )
    .expect("renders");
    (sink, st)
}

fn same(a: &MemorySink, b: &MemorySink) -> bool {
    a.rgba.len() == b.rgba.len()
        && a.rgba
            .iter()
            .zip(&b.rgba)
            .all(|(p, q)| p.map(f32::to_bits) == q.map(f32::to_bits))
        && a.z
            .iter()
            .zip(&b.z)
            .all(|(p, q)| p.to_bits() == q.to_bits())
}

/// The bunny at 160²: depth and invisibility coherence each avoid work and change
/// nothing; nor do threads or strip height.
#[test]
fn bunny_coherence_threads_and_strips_leave_the_image_unchanged() {
    let mut scene = Scene::load(Path::new("scenes/bunny.toml")).unwrap();
    scene.render.hider = HiderKind::Scanline;
    scene.image.width = 160;
    scene.image.height = 160;
    let (base, st) = run(&scene, 2);
    assert!(st.depth_evals_saved_depth_coherence > 0, "{st}");
    assert!(st.depth_evals_saved_invisibility > 0, "{st}");
    for (depth, invis) in [(false, true), (true, false), (false, false)] {
        let mut s = scene.clone();
        s.render.depth_coherence = depth;
        s.render.invisibility_coherence = invis;
        let (img, st2) = run(&s, 1);
        assert!(same(&base, &img), "coherence depth={depth} invis={invis}");
        if !depth {
            assert_eq!(st2.depth_evals_saved_depth_coherence, 0);
        }
        if !invis {
            assert_eq!(st2.depth_evals_saved_invisibility, 0);
        }
    }
    for strip in [1, 7, 64] {
        let mut s = scene.clone();
        s.render.strip_height = strip;
        assert!(same(&base, &run(&s, 1).0), "strip height {strip}");
    }
}

/// Per-sample visible primitive of both hiders over a whole scene, tile by tile
/// like the scheduler (16-row strips plus a one-pixel margin).
fn ids_both(scene: &Scene, coh: scanline::Coherence) -> (Vec<u32>, Vec<u32>, Stats) {
    let proj = scene
        .camera
        .projection(scene.image.width, scene.image.height);
    let world = WorldTriangles::from_scene(scene, &proj);
    let table = PrimTable::build(scene, &world, &proj);
    let prims: Vec<u32> = (0..table.tris.len() as u32).collect();
    let pattern = SamplePattern::new(scene.image.samples, scene.image.seed);
    let (mut ra, mut rb, mut st) = (Vec::new(), Vec::new(), Stats::default());
    for y in (0..scene.image.height as i64).step_by(16) {
        let rect = Rect {
            x0: 0,
            y0: y,
            x1: scene.image.width as i64,
            y1: (y + 16).min(scene.image.height as i64),
        }
        .grow(1);
        let mut a = scanrender::film::SampleBuffer::new(rect, &pattern, glam::Vec3::ZERO);
        let mut b = a.clone();
        ra.extend(reference::visible_ids(&table, &prims, &mut a, &mut st));
        rb.extend(scanline::visible_ids(
            &table, &prims, &mut b, coh, true, &mut st,
        ));
    }
    (ra, rb, st)
}

/// Foley Fig. 15.40(c): a cube whose front face is cut away by the near plane. The
/// inner faces are hidden by the front face on the lines above the cut and must be
/// promoted from the invisible table as soon as the front face ends.
#[test]
fn cube_with_clipped_front_face_renders_like_the_reference() {
    let text = r#"
        [image]
        width = 96
        height = 96
        samples = 4
        [camera]
        eye = [0.0, 0.0, 1.6]
        look_at = [0.0, 0.3, -1.0]
        fov_y = 70.0
        near = 0.6
        [[light]]
        type = "ambient"
        [[object]]
        type = "polygon"
        vertices = [[-1,-1,1],[1,-1,1],[1,1,1],[-1,1,1]]
        [[object]]
        type = "polygon"
        vertices = [[-1,-1,-1],[-1,1,-1],[1,1,-1],[1,-1,-1]]
        [[object]]
        type = "polygon"
        vertices = [[-1,-1,-1],[1,-1,-1],[1,-1,1],[-1,-1,1]]
        [[object]]
        type = "polygon"
        vertices = [[-1,1,-1],[-1,1,1],[1,1,1],[1,1,-1]]
        [[object]]
        type = "polygon"
        vertices = [[-1,-1,-1],[-1,-1,1],[-1,1,1],[-1,1,-1]]
        [[object]]
        type = "polygon"
        vertices = [[1,-1,-1],[1,1,-1],[1,1,1],[1,-1,1]]
    "#;
    let scene = Scene::from_toml_str(Path::new("cube.toml"), text).unwrap();
    let coh = scanline::Coherence {
        depth: true,
        invisibility: true,
    };
    let (a, b, st) = ids_both(&scene, coh);
    let differ = a.iter().zip(&b).filter(|(p, q)| p != q).count();
    assert_eq!(differ, 0, "{differ} samples differ; {st}");
    // The case must actually have exercised the invisible table and its promotion.
    assert!(st.invisible_polygon_lines > 0, "{st}");
    assert!(st.line_redos > 0, "{st}");
    // And the near plane must really have cut the front face.
    let proj = scene.camera.projection(96, 96);
    let world = WorldTriangles::from_scene(&scene, &proj);
    assert!(PrimTable::build(&scene, &world, &proj).clipped > 0);
}

fn psnr(a: &MemorySink, b: &MemorySink) -> f64 {
    let mut se = 0.0;
    for (p, q) in a.rgba.iter().zip(&b.rgba) {
        for c in 0..3 {
            let d = f64::from(p[c].clamp(0.0, 1.0)) - f64::from(q[c].clamp(0.0, 1.0));
            se += d * d;
        }
    }
    let mse = se / (3 * a.rgba.len()) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    }
}

/// A checkerboard from interpolated texture coordinates on a plane receding to the
/// horizon: perspective-correct interpolation must match the reference per sample.
#[test]
fn checkerboard_to_the_horizon_matches_the_reference() {
    let text = r#"
        [image]
        width = 128
        height = 96
        samples = 4
        background = [0.2, 0.3, 0.8]
        [render]
        shading_rate = 0.25
        [camera]
        eye = [0.0, 1.0, 0.0]
        look_at = [0.0, 0.9, -10.0]
        fov_y = 60.0
        near = 0.1
        far = 10000.0
        [[material]]
        name = "check"
        shader = "checker"
        checker_scale = 200.0
        color = [1.0, 1.0, 1.0]
        color2 = [0.0, 0.0, 0.0]
        [[object]]
        type = "polygon"
        material = "check"
        vertices = [[-500, 0, 5], [500, 0, 5], [500, 0, -2000], [-500, 0, -2000]]
    "#;
    let mut scene = Scene::from_toml_str(Path::new("checker.toml"), text).unwrap();
    scene.render.hider = HiderKind::Reference;
    let (r, _) = run(&scene, 2);
    scene.render.hider = HiderKind::Scanline;
    let (s, _) = run(&scene, 2);
    let p = psnr(&r, &s);
    eprintln!("checker PSNR per-sample shading: {p:.1} dB");
    assert!(p >= 45.0, "PSNR {p:.1} dB");
    // Shading once per pixel per triangle (the default) is an approximation: report it.
    scene.render.shading_rate = 1.0;
    let (s1, _) = run(&scene, 2);
    eprintln!("checker PSNR per-pixel shading: {:.1} dB", psnr(&r, &s1));
}

/// Exact horizontal coverage: with one sub-scanline per row and a width-1 box filter,
/// a pixel in a row fully inside a white square on black holds exactly the length of
/// its overlap with the square's projected x-extent (split over the two triangles
/// where the diagonal crosses it); and it stays independent of threads and strips.
#[test]
fn exact_coverage_integrates_edges_exactly() {
    let text = r#"
[image]
width = 40
height = 30
samples = 1
filter = "box"
filter_width = 1.0
background = [0.0, 0.0, 0.0]
[render]
coverage = "exact"
[camera]
eye = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
[[material]]
name = "white"
shader = "constant"
color = [1.0, 1.0, 1.0]
[[object]]
type = "polygon"
vertices = [[-1.3, -1.1, 0.0], [1.2, -1.1, 0.0], [1.2, 1.05, 0.0], [-1.3, 1.05, 0.0]]
material = "white"
"#;
    let mut scene = Scene::from_toml_str(Path::new("exact.toml"), text).unwrap();
    let (img, _) = run(&scene, 2);
    let proj = scene.camera.projection(40, 30);
    let corner = |x: f32, y: f32| proj.camera_to_raster(proj.to_camera(glam::Vec3::new(x, y, 0.0)));
    let (xl, yt) = corner(-1.3, 1.05);
    let (xr, yb) = corner(1.2, -1.1);
    let mut checked = 0;
    for py in (yt.ceil() as usize)..(yb.floor() as usize) {
        for px in 0..40 {
            let (a, b) = (px as f64, px as f64 + 1.0);
            let want = (b.min(xr) - a.max(xl)).max(0.0);
            let got = img.rgba[py * 40 + px];
            assert!(
                (f64::from(got[3]) - want).abs() < 1e-5 && (f64::from(got[0]) - want).abs() < 1e-5,
                "pixel ({px},{py}): {got:?}, want {want}"
            );
            checked += usize::from(want > 0.0 && want < 1.0);
        }
    }
    assert!(checked >= 20, "only {checked} edge pixels checked");
    scene.render.strip_height = 7;
    let (img7, _) = run(&scene, 1);
    assert!(
        same(&img, &img7),
        "strip height or threads changed the image"
    );
}

/// Exact coverage converges to the same image as many point samples: the bunny with
/// 16 exact sub-scanlines against 256 jittered samples per pixel.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn exact_coverage_agrees_with_dense_point_sampling() {
    let mut scene = Scene::load(Path::new("scenes/bunny.toml")).unwrap();
    scene.image.width = 160;
    scene.image.height = 160;
    scene.image.samples = 256;
    let (dense, _) = run(&scene, 2);
    scene.image.samples = 16;
    scene.render.exact_coverage = true;
    let (exact, _) = run(&scene, 2);
    let p = psnr(&dense, &exact);
    eprintln!("exact 16 sub-scanlines vs 256 jittered samples: {p:.1} dB");
    assert!(p >= 40.0, "{p:.1} dB");
}

/// Gouraud materials: the scan-line hider's colour planes and the reference hider's
/// per-sample barycentrics interpolate the same vertex colours, perspective-correctly;
/// with every sample shaded the images agree to rounding. And Gouraud differs from
/// Phong (the highlight is lost between vertices), so the path is really taken.
#[test]
fn gouraud_colours_agree_with_the_reference() {
    let mut scene = Scene::load(Path::new("scenes/bunny.toml")).unwrap();
    scene.image.width = 160;
    scene.image.height = 160;
    scene.render.shading_rate = 0.5;
    let phong = run(&scene, 2).0;
    for m in &mut scene.materials {
        m.interpolation = scanrender::shading::Interpolation::Gouraud;
    }
    let scan = run(&scene, 2).0;
    scene.render.hider = HiderKind::Reference;
    let reference = run(&scene, 2).0;
    let p = psnr(&scan, &reference);
    let q = psnr(&scan, &phong);
    eprintln!("gouraud scanline vs reference: {p:.1} dB; vs phong: {q:.1} dB");
    assert!(p >= 60.0, "{p:.1} dB");
    assert!(q < 55.0, "gouraud looks like phong: {q:.1} dB");
}
