//! Numerical stress of visibility: near/far ratios from 1e2 to 1e7 with two
//! parallel surfaces 0.1 % of their distance apart, and coplanar overlapping
//! polygons (the tie rule). Each case runs in every hider, checks every pixel and
//! depth for NaN and infinity, and prints each hider's PSNR against the reference
//! hider (`--nocapture`).
//!
//! Depth is a camera-space distance in f32 in every hider (not a normalised
//! 1/z with a near/far range), so its precision is relative (2^-24) and the ratio of
//! far to near does not enter it: 0.1 % apart is 16 000 ulps apart at any ratio.
//!
//! The tie rule (docs/architecture.md, "Visibility"; `hider::depth`): depths within
//! a relative 2^-20 of each other go to the surface listed first in the scene file
//! (the smaller stable key: object, then primitive), in every hider.

mod common;

use common::stress::*;

/// Two planes tilted 17° about x: green (listed first) at distance `d`·1.001
/// covering the frame, red at `d` covering the left half. The right one — red on
/// the left, green on the right — must win in every pixel away from the seam.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn the_nearer_of_two_close_parallel_planes_wins_at_every_near_far_ratio() {
    let (w, h) = (64u32, 48u32);
    let near = 0.01;
    for k in 2..=7 {
        let ratio = 10f64.powi(k);
        let far = near * ratio;
        let d = 0.5 * far;
        let tilt = 0.3f64; // z rises 0.3 per unit of y
        let plane = |dist: f64, x0: f64, x1: f64| {
            let e = dist; // a half-extent well beyond the frame (fov 40°)
            [
                [x0, -e, -dist - tilt * e],
                [x1, -e, -dist - tilt * e],
                [x1, e, -dist + tilt * e],
                [x0, e, -dist + tilt * e],
            ]
        };
        let rest = polygon("green", &plane(d * 1.001, -d * 1.001, d * 1.001))
            + &polygon("red", &plane(d, -d, 0.0));
        let s = scene(
            &format!("width = {w}\nheight = {h}\nsamples = 4\nfilter = \"box\"\nfilter_width = 1.0"),
            &format!(
                "eye = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nfov_y = 40.0\nnear = {near:?}\nfar = {far:?}"
            ),
            &rest,
        );
        let outs = all_hiders(&format!("near/far {ratio:e}"), &s, 40.0);
        for o in &outs {
            for y in 0..h as usize {
                for x in (0..w as usize).filter(|&x| x + 1 < w as usize / 2 || x > w as usize / 2) {
                    let p = o.rgba[y * w as usize + x];
                    let red_expected = x < w as usize / 2;
                    assert_eq!(
                        p[0] > p[1],
                        red_expected,
                        "near/far {ratio:e}, {:?}: pixel ({x}, {y}) = {p:?}",
                        o.hider
                    );
                }
            }
        }
    }
}

/// Coplanar overlapping squares, fronto-parallel (every depth exact): the square
/// listed first wins the overlap in every hider, whichever colour it has.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn coplanar_overlap_goes_to_the_surface_listed_first_in_every_hider() {
    let a = [
        [-1.0, -1.0, 0.0],
        [0.6, -1.0, 0.0],
        [0.6, 0.6, 0.0],
        [-1.0, 0.6, 0.0],
    ];
    let b = [
        [-0.6, -0.6, 0.0],
        [1.0, -0.6, 0.0],
        [1.0, 1.0, 0.0],
        [-0.6, 1.0, 0.0],
    ];
    for (first, second) in [("red", "green"), ("green", "red")] {
        let s = scene(
            "width = 48\nheight = 48\nsamples = 4\nfilter = \"box\"\nfilter_width = 1.0",
            "eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 30.0",
            &(polygon(first, &a) + &polygon(second, &b)),
        );
        let outs = all_hiders(&format!("coplanar, {first} first"), &s, 60.0);
        // The overlap [-0.6, 0.6]² spans raster x, y in about [13, 35]: its inner
        // pixels must show the first square's colour.
        for o in &outs {
            for y in 16..32 {
                for x in 16..32 {
                    let p = o.rgba[y * 48 + x];
                    assert_eq!(
                        p[0] > p[1],
                        first == "red",
                        "{first} first, {:?}: pixel ({x}, {y}) = {p:?}",
                        o.hider
                    );
                }
            }
        }
    }
}

/// Coplanar overlapping squares in a tilted plane: the two squares' triangles
/// interpolate depth from different vertices (rounded to f32) and each hider
/// rounds its own way — the scan-line hider's f64 planes, the reference hider's
/// per-sample depths and Reyes's micropolygons — so an exact-equality tie would
/// z-fight, in a different pattern per hider. The tie band (`hider::depth`) makes
/// the square listed first win the whole overlap in every hider, whichever colour
/// it has; the overlap is where each square alone covers a pixel fully.
#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn tilted_coplanar_overlap_goes_to_the_surface_listed_first_in_every_hider() {
    let tilt = |p: [f64; 3]| [p[0], p[1] * 0.6, p[1] * 0.8];
    let a = [
        [-1.0, -1.0, 0.0],
        [0.6, -1.0, 0.0],
        [0.6, 0.6, 0.0],
        [-1.0, 0.6, 0.0],
    ]
    .map(tilt);
    let b = [
        [-0.6, -0.6, 0.0],
        [1.0, -0.6, 0.0],
        [1.0, 1.0, 0.0],
        [-0.6, 1.0, 0.0],
    ]
    .map(tilt);
    let image = "width = 48\nheight = 48\nsamples = 4\nfilter = \"box\"\nfilter_width = 1.0";
    let camera = "eye = [0.3, 0.2, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 30.0";
    let alone = |q: &[[f64; 3]; 4]| {
        render_with(
            &scene(image, camera, &polygon("red", q)),
            scanrender::scene::HiderKind::Reference,
        )
    };
    let (ma, mb) = (alone(&a), alone(&b));
    let overlap: Vec<usize> = (0..48 * 48)
        .filter(|&i| ma.rgba[i][3] >= 1.0 && mb.rgba[i][3] >= 1.0)
        .collect();
    assert!(overlap.len() > 200, "overlap of {} pixels", overlap.len());
    for (first, second, qa, qb) in [("red", "green", &a, &b), ("green", "red", &b, &a)] {
        let s = scene(image, camera, &(polygon(first, qa) + &polygon(second, qb)));
        let what = format!("tilted coplanar, {first} first");
        let outs = all_hiders(&what, &s, 40.0);
        for o in &outs {
            let wrong = overlap
                .iter()
                .filter(|&&i| (o.rgba[i][0] > o.rgba[i][1]) != (first == "red"))
                .count();
            eprintln!(
                "{what}, {:?}: {wrong} of {} overlap pixels not the first's colour; red fraction {:.3}",
                o.hider,
                overlap.len(),
                red_fraction(o)
            );
            assert_eq!(wrong, 0, "{what}, {:?}", o.hider);
        }
    }
}
