//! RIB scenes against Aqsis 1.8.4 (issue 15, acceptance 1): the bundled
//! public-domain scenes rendered by both hiders, compared with Aqsis's images as
//! `../shared/peers/compare.py` does (PSNR over 8-bit RGB). The Reyes hider must
//! reach 35 dB, the scan-line hider 32 dB. The non-bundled scenes (Utah teapot,
//! Gumbo) are measured by `bench/rib.sh`; the table is in docs/rib.md.

mod common;

use common::*;

fn rgb8(path: &std::path::Path) -> Vec<[u8; 3]> {
    image::open(path)
        .unwrap()
        .to_rgb8()
        .pixels()
        .map(|p| p.0)
        .collect()
}

fn psnr(a: &[[u8; 3]], b: &[[u8; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mut se = 0.0f64;
    for (p, q) in a.iter().zip(b) {
        for c in 0..3 {
            let d = (f64::from(p[c]) - f64::from(q[c])) / 255.0;
            se += d * d;
        }
    }
    10.0 * (1.0 / (se / (a.len() * 3) as f64)).log10()
}

fn against_aqsis(scene: &str, hider: &str, min_db: f64) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.png");
    let rib = root().join("scenes/rib").join(format!("{scene}.rib"));
    let o = render_cli(&rib, &out, &["--hider", hider, "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reference = root().join("tests/data/aqsis").join(format!("{scene}.png"));
    let db = psnr(&rgb8(&out), &rgb8(&reference));
    eprintln!("{scene} {hider}: {db:.2} dB");
    assert!(
        db >= min_db,
        "{scene} with {hider}: {db:.2} dB < {min_db} dB"
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn quadrics_reyes() {
    against_aqsis("quadrics", "reyes", 35.0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn quadrics_scanline() {
    against_aqsis("quadrics", "scanline", 32.0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn patchmesh_reyes() {
    against_aqsis("patchmesh", "reyes", 35.0);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn patchmesh_scanline() {
    against_aqsis("patchmesh", "scanline", 32.0);
}

/// Transparent quadrics composite each layer once: a constant sphere of opacity
/// 0.4 seen through shows 1 − 0.6² everywhere inside its silhouette (a split's
/// inner edge once ran from a pole's corner to the midpoint and folded the grid,
/// so micropolygons overlapped and composited twice).
#[test]
fn transparent_quadric_layers_composite_once() {
    let rib = "Format 48 48 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 30\nTranslate 0 0 5\nWorldBegin\nColor [1 1 1]\nOpacity [0.4 0.4 0.4]\nSurface \"constant\"\nSphere 1 -1 1 360\nTranslate 0 0 -2\nDisk 0 0.15 360\nWorldEnd\n";
    let s = scanrender::scene::rib::from_bytes(
        std::path::Path::new("t.rib"),
        rib.as_bytes(),
        &scanrender::shading::NodeRegistry::default(),
    )
    .unwrap();
    use scanrender::scene::HiderKind;
    for hider in [HiderKind::Reyes, HiderKind::Scanline, HiderKind::Reference] {
        let mut s = s.clone();
        s.render.hider = hider;
        let mut sink = scanrender::sink::MemorySink::default();
        scanrender::render(&s, &Default::default(), &mut sink).unwrap();
        // Pixels well inside the sphere's silhouette (radius ≈ 18 px) but
        // outside the disk's (≈ 4.5 px): two layers.
        let (w, c) = (48i64, 24.0f64);
        for y in 0..w {
            for x in 0..w {
                let r = ((x as f64 + 0.5 - c).powi(2) + (y as f64 + 0.5 - c).powi(2)).sqrt();
                if (7.0..15.0).contains(&r) {
                    let p = sink.rgba[(y * w + x) as usize];
                    assert!((p[3] - 0.64).abs() < 1e-3, "{hider:?} ({x}, {y}): {p:?}");
                }
            }
        }
    }
}
