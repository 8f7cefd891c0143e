//! The same scene and seed give bit-identical pixels whatever the thread count,
//! strip height, tile size, or crop window.

mod common;

use scanrender::film::Rect;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

fn teapot() -> Scene {
    let mut s = Scene::load(&common::root().join("scenes/teapot.toml")).unwrap();
    s.image.width = 61;
    s.image.height = 47;
    s.image.samples = 4;
    s
}

fn run(scene: &Scene, threads: usize, crop: Option<Rect>) -> MemorySink {
    let mut sink = MemorySink::default();
    render(scene, &RenderOptions { threads, crop }, &mut sink).unwrap();
    sink
}

fn bits(s: &MemorySink) -> Vec<u32> {
    s.rgba
        .iter()
        .flatten()
        .chain(&s.z)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn threads_strips_and_tiles_do_not_change_a_bit() {
    let base = teapot();
    let want = bits(&run(&base, 1, None));
    assert!(want.iter().any(|&b| b != want[0]), "image is not blank");
    for (threads, strip, bucket) in [(2, 16, 16), (2, 1, 16), (1, 7, 5), (2, 64, 64), (3, 13, 1)] {
        let mut s = base.clone();
        s.render.strip_height = strip;
        s.render.bucket_size = Some(bucket);
        let got = run(&s, threads, None);
        assert_eq!(
            bits(&got),
            want,
            "threads {threads} strip {strip} bucket {bucket}"
        );
    }
}

#[test]
fn strips_arrive_in_order_and_tile_the_image() {
    let mut s = teapot();
    s.render.strip_height = 10;
    let sink = run(&s, 2, None);
    let mut y = 0;
    for &(y0, rows) in &sink.strips {
        assert_eq!(y0, y);
        y += rows;
    }
    assert_eq!(y, 47);
    assert_eq!(sink.rgba.len(), 61 * 47);
}

#[test]
fn crop_windows_equal_the_same_window_of_the_full_image() {
    let mut scene = teapot();
    scene.image.filter = scanrender::filter::FilterKind::Mitchell;
    scene.image.filter_width = 4.0;
    let full = run(&scene, 2, None);
    let w = full.width as usize;
    for (x0, x1, y0, y1) in [
        (0, 61, 0, 47),
        (10, 30, 5, 20),
        (0, 1, 0, 1),
        (60, 61, 46, 47),
        (3, 50, 17, 18),
    ] {
        let crop = run(&scene, 2, Some(Rect { x0, x1, y0, y1 }));
        assert_eq!(
            (crop.width, crop.height),
            ((x1 - x0) as u32, (y1 - y0) as u32)
        );
        for y in y0..y1 {
            for x in x0..x1 {
                let c = (y - y0) as usize * crop.width as usize + (x - x0) as usize;
                let f = y as usize * w + x as usize;
                assert_eq!(
                    crop.rgba[c].map(f32::to_bits),
                    full.rgba[f].map(f32::to_bits),
                    "({x},{y})"
                );
                assert_eq!(crop.z[c].to_bits(), full.z[f].to_bits());
            }
        }
    }
}

#[test]
fn seeds_change_the_samples() {
    let a = teapot();
    let mut b = a.clone();
    b.image.seed = 99;
    assert_ne!(bits(&run(&a, 2, None)), bits(&run(&b, 2, None)));
}
