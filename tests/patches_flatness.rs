//! Flatness tolerance vs the real screen-space error (issue 4, acceptance 5).
//!
//! The teapot of `scenes/teapot-patches.toml` (800×600, its own camera) is
//! subdivided exactly as a render does it, for flatness 2, 1, 0.5, 0.25 and 0.1
//! pixels. For every emitted quad, at a 9×9 grid of (s, t) over its parameter
//! rectangle, the quad's bilinear interpolation of its (projected, drawn) corners
//! is compared with the projection of the true surface point S(s, t): the largest
//! distance must not exceed the tolerance. The drawn corners include the vertices
//! that T-junction snapping moved onto chords.
//!
//! `cargo test --release --test patches_flatness -- --nocapture` prints the table
//! for docs/benchmarks.md (pieces, bilinear error, and the error of the two
//! triangles actually rasterised, split along the (s0,t0)–(s1,t1) diagonal).

#![allow(clippy::needless_range_loop)] // control-net indices

use std::path::Path;

use glam::{DVec2, DVec3};
use scanrender::camera::Projection;
use scanrender::geometry::bicubic::BezierPatch;
use scanrender::patchscan::{to_camera, DPatch, PatchScan, Quad};
use scanrender::scene::Shape;
use scanrender::Scene;

fn eval(p: &DPatch, s: f64, t: f64) -> DVec3 {
    p.eval(s, t)
}

fn raster(proj: &Projection, p: DVec3) -> DVec2 {
    let (x, y) = proj.camera_to_raster_f64(p);
    DVec2::new(x, y)
}

pub struct Measure {
    pub quads: usize,
    pub splits: u64,
    /// Max distance, bilinear quad vs surface at the same (s, t), pixels.
    pub bilinear: f64,
    /// The same for the two rasterised triangles (piecewise linear in (s, t)).
    pub triangles: f64,
}

fn measure(patches: &[BezierPatch], proj: &Projection, w: u32, h: u32, tol: f64) -> Measure {
    let region = [0.0, 0.0, f64::from(w), f64::from(h)];
    let mut scan = PatchScan::new(proj, tol, region);
    let cam: Vec<DPatch> = patches.iter().map(|p| to_camera(p, proj)).collect();
    for (i, p) in cam.iter().enumerate() {
        scan.add(*p, i as u32);
    }
    // Lazily, one scan line at a time, as a render does.
    let mut quads: Vec<Quad> = Vec::new();
    for y in 0..h {
        scan.advance(f64::from(y), &mut quads);
    }
    scan.finish(&mut quads);
    assert_eq!(scan.stats.forced, 0, "no piece stopped at the depth limit");
    const N: usize = 8;
    let (mut bil, mut tri) = (0f64, 0f64);
    for q in &quads {
        let c = q.p.map(|p| raster(proj, p));
        let (s0, s1) = (q.st[0].x, q.st[1].x);
        let (t0, t1) = (q.st[0].y, q.st[3].y);
        for i in 0..=N {
            for j in 0..=N {
                let (a, b) = (i as f64 / N as f64, j as f64 / N as f64);
                let truth = raster(
                    proj,
                    eval(
                        &cam[q.patch as usize],
                        s0 + (s1 - s0) * a,
                        t0 + (t1 - t0) * b,
                    ),
                );
                let bl =
                    (c[0] * (1.0 - a) + c[1] * a) * (1.0 - b) + (c[3] * (1.0 - a) + c[2] * a) * b;
                // Triangles (0,1,2) and (0,2,3) over the parameter square.
                let tr = if a >= b {
                    c[0] * (1.0 - a) + c[1] * (a - b) + c[2] * b
                } else {
                    c[0] * (1.0 - b) + c[2] * a + c[3] * (b - a)
                };
                bil = bil.max((bl - truth).length());
                tri = tri.max((tr - truth).length());
            }
        }
    }
    Measure {
        quads: quads.len(),
        splits: scan.stats.splits,
        bilinear: bil,
        triangles: tri,
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore)]
fn quads_are_within_the_flatness_tolerance_of_the_teapot() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/teapot-patches.toml");
    let scene = Scene::load(&path).unwrap();
    let Shape::Patches(patches) = &scene.objects[0].shape else {
        panic!("the teapot is patches");
    };
    let (w, h) = (scene.image.width, scene.image.height);
    let proj = scene.camera.projection(w, h);
    eprintln!("| flatness (px) | quads | splits | max error, bilinear (px) | max error, 2 triangles (px) |");
    eprintln!("|---:|---:|---:|---:|---:|");
    let mut prev = 0;
    for tol in [2.0, 1.0, 0.5, 0.25, 0.1] {
        let m = measure(patches, &proj, w, h, tol);
        eprintln!(
            "| {tol} | {} | {} | {:.4} | {:.4} |",
            m.quads, m.splits, m.bilinear, m.triangles
        );
        assert!(
            m.bilinear <= tol,
            "flatness {tol}: quads are {} px from the surface",
            m.bilinear
        );
        assert!(m.quads > prev, "a finer tolerance gives more pieces");
        prev = m.quads;
    }
}
