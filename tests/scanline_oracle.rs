//! Oracle agreement of the scan-line hider: per-sample visible primitive equal to the
//! reference hider's over random scenes of interpenetrating triangles, with and
//! without coherence, on whole images and on strips.
//!
//! The full 500-scene run is release-only (`cargo test --release --test
//! scanline_oracle`); debug builds run a smaller sample of the same generator.

use std::cell::RefCell;

use glam::Vec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use scanrender::film::{Rect, SampleBuffer};
use scanrender::hider::reference;
use scanrender::hider::scanline::{self, Coherence};
use scanrender::sampler::SamplePattern;
use scanrender::screen::{PrimTable, ScreenTri};
use scanrender::stats::Stats;

const W: i64 = 32;
const H: i64 = 24;

/// A tiny deterministic generator (the proptest value is its seed).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn f(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Random triangles: slivers, shared edges and vertices, vertices exactly on sample
/// positions and pixel corners, near-horizontal and near-vertical edges, triangles
/// crossing the image border; depths random so they interpenetrate.
fn scene(seed: u64, pattern: &SamplePattern) -> PrimTable {
    let mut rng = Rng(seed);
    let n = 2 + rng.below(14) as usize;
    let mut verts: Vec<(f64, f64, f32)> = Vec::new();
    let mut tris = Vec::new();
    for t in 0..n {
        let mut v = [(0.0, 0.0, 1.0f32); 3];
        for (k, vk) in v.iter_mut().enumerate() {
            let z = rng.range(1.0, 10.0) as f32;
            *vk = match rng.below(8) {
                // Reuse a vertex (shared vertices / edges).
                0 | 1 if !verts.is_empty() => {
                    let i = rng.below(verts.len() as u64) as usize;
                    let (x, y, z0) = verts[i];
                    (x, y, if rng.below(2) == 0 { z0 } else { z })
                }
                // Exactly on a sample position.
                2 => {
                    let (px, py) = (rng.below(W as u64) as i64, rng.below(H as u64) as i64);
                    let (x, y) = pattern.position(px, py, rng.below(u64::from(pattern.spp)) as u32);
                    (x, y, z)
                }
                // On a pixel corner or half.
                3 => (
                    rng.below(2 * W as u64 + 8) as f64 * 0.5 - 2.0,
                    rng.below(2 * H as u64 + 8) as f64 * 0.5 - 2.0,
                    z,
                ),
                // Near-horizontal / near-vertical to the previous vertex.
                4 if k > 0 => {
                    let (x, y, _) = v_prev(&verts, k);
                    if rng.below(2) == 0 {
                        (
                            rng.range(-6.0, W as f64 + 6.0),
                            y + rng.range(-1e-6, 1e-6),
                            z,
                        )
                    } else {
                        (
                            x + rng.range(-1e-6, 1e-6),
                            rng.range(-6.0, H as f64 + 6.0),
                            z,
                        )
                    }
                }
                _ => (
                    rng.range(-6.0, W as f64 + 6.0),
                    rng.range(-6.0, H as f64 + 6.0),
                    z,
                ),
            };
            let _ = t;
            verts.push(*vk);
        }
        // Slivers: sometimes pull the third vertex onto the first edge, nearly.
        if rng.below(8) == 0 {
            let s = rng.f();
            v[2].0 = v[0].0 + (v[1].0 - v[0].0) * s + rng.range(-1e-3, 1e-3);
            v[2].1 = v[0].1 + (v[1].1 - v[0].1) * s + rng.range(-1e-3, 1e-3);
        }
        tris.push(ScreenTri {
            x: [v[0].0, v[1].0, v[2].0],
            y: [v[0].1, v[1].1, v[2].1],
            z: [v[0].2, v[1].2, v[2].2],
            bary: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            object: 0,
            tri: t as u32,
            // Keys in an order unrelated to the table order, so the tie rule is
            // exercised independently of it.
            key: (t as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 1,
        });
    }
    tris.sort_by(|a, b| a.bound().1.partial_cmp(&b.bound().1).unwrap());
    PrimTable {
        tris,
        culled: 0,
        clipped: 0,
    }
}

fn v_prev(verts: &[(f64, f64, f32)], _k: usize) -> (f64, f64, f32) {
    *verts.last().expect("k > 0")
}

#[derive(Default)]
struct Tally {
    samples: u64,
    mismatches: u64,
    non_tie: u64,
}

/// Compares both hiders on the image cut into strips of `strip` rows (plus a
/// one-pixel margin, like the scheduler's tiles).
fn compare(table: &PrimTable, pattern: &SamplePattern, strip: i64, coh: Coherence, t: &mut Tally) {
    let prims: Vec<u32> = (0..table.tris.len() as u32).collect();
    let mut y = 0;
    while y < H {
        let rect = Rect {
            x0: 0,
            y0: y,
            x1: W,
            y1: (y + strip).min(H),
        }
        .grow(1);
        let mut a = SampleBuffer::new(rect, pattern, Vec3::ZERO);
        let mut b = a.clone();
        let mut st = Stats::default();
        let ra = reference::visible_ids(table, &prims, &mut a, &mut st);
        let rb = scanline::visible_ids(table, &prims, &mut b, coh, true, &mut st);
        // Without per-sample depth (the PNG path; the invisibility profile then
        // comes from the span planes) the visible primitives must not change.
        let mut c = SampleBuffer::new(rect, pattern, Vec3::ZERO);
        let rc = scanline::visible_ids(table, &prims, &mut c, coh, false, &mut st);
        assert_eq!(rb, rc, "{coh:?} strip {strip}: depth-less run differs");
        for k in 0..ra.len() {
            t.samples += 1;
            if ra[k] != rb[k] {
                t.mismatches += 1;
                if a.depth[k] != b.depth[k] || ra[k] == u32::MAX || rb[k] == u32::MAX {
                    t.non_tie += 1;
                    if std::env::var("SCANRENDER_ORACLE_DUMP").is_ok() && t.non_tie == 1 {
                        for (i, tri) in table.tris.iter().enumerate() {
                            eprintln!("tri {i}: {tri:?}");
                        }
                    }
                    eprintln!(
                        "{coh:?} strip {strip}: sample {k} at {:?}: reference {} (z {}) vs scanline {} (z {})",
                        a.position(k),
                        ra[k],
                        a.depth[k],
                        rb[k],
                        b.depth[k]
                    );
                }
            } else if ra[k] != u32::MAX {
                // Same primitive: the depth must be the oracle's to the bit.
                assert_eq!(
                    a.depth[k].to_bits(),
                    b.depth[k].to_bits(),
                    "depth of sample {k}"
                );
            }
        }
        y += strip;
    }
}

fn run(cases: u32) {
    let tally = RefCell::new(Tally::default());
    // A fixed generator seed: CI must see the same 500 scenes every run (set
    // SCANRENDER_ORACLE_SEED to explore others).
    let seed: u64 = std::env::var("SCANRENDER_ORACLE_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x5ca1_ab1e);
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let mut runner = TestRunner::new_with_rng(
        Config {
            cases,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes),
    );
    runner
        .run(&(any::<u64>(), 1u32..4, 1i64..9), |(seed, spp_k, strip)| {
            let spp = [1, 4, 4, 2][spp_k as usize];
            let pattern = SamplePattern::new(spp, seed >> 7);
            let table = scene(seed, &pattern);
            let mut t = tally.borrow_mut();
            for (depth, invisibility) in [(true, true), (false, false), (true, false)] {
                let coh = Coherence {
                    depth,
                    invisibility,
                };
                compare(&table, &pattern, strip, coh, &mut t);
                compare(&table, &pattern, H, coh, &mut t);
            }
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!(
        "{} samples, {} differ ({} at exact depth ties, {} otherwise)",
        t.samples,
        t.mismatches,
        t.mismatches - t.non_tie,
        t.non_tie
    );
    // Only exact depth ties may differ, and they must be rare (≤ 0.01 %).
    assert_eq!(t.non_tie, 0);
    assert!(t.mismatches as f64 <= 1e-4 * t.samples as f64);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "500 scenes: run with --release")]
fn agrees_with_reference_on_500_random_scenes() {
    run(500);
}

#[test]
fn agrees_with_reference_on_random_scenes_quick() {
    run(60);
}
