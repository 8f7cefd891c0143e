//! Helpers of the numerical stress tests (tests/stress_*.rs): render a scene in
//! every hider, check that no NaN or infinity reached a pixel or the depth channel,
//! and measure each hider against the reference hider (the oracle).

use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

pub const HIDERS: [HiderKind; 3] = [HiderKind::Reference, HiderKind::Scanline, HiderKind::Reyes];

/// One render.
pub struct Out {
    pub hider: HiderKind,
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    pub z: Vec<f32>,
    pub stats: Stats,
}

/// Renders `scene` with `hider` (everything else as the scene says).
pub fn render_with(scene: &Scene, hider: HiderKind) -> Out {
    let mut s = scene.clone();
    s.render.hider = hider;
    if hider != HiderKind::Scanline {
        s.render.exact_coverage = false;
    }
    let mut sink = MemorySink::default();
    let stats = render(&s, &RenderOptions::default(), &mut sink)
        .unwrap_or_else(|e| panic!("{hider:?}: {e}"));
    Out {
        hider,
        width: sink.width,
        height: sink.height,
        rgba: sink.rgba,
        z: sink.z,
        stats,
    }
}

/// No NaN or infinity in any colour channel, alpha in [0, 1], and a depth that is
/// a number > 0: finite wherever a sample of the pixel's own hit a surface (full
/// coverage), +∞ — the "no surface" value of the depth channel — only where none
/// did.
pub fn check_finite(what: &str, o: &Out) {
    for (i, (p, &z)) in o.rgba.iter().zip(&o.z).enumerate() {
        let (x, y) = (i % o.width as usize, i / o.width as usize);
        assert!(
            p.iter().all(|c| c.is_finite()),
            "{what} ({:?}): pixel ({x}, {y}) = {p:?}",
            o.hider
        );
        assert!(
            (0.0..=1.0 + 1e-5).contains(&p[3]),
            "{what} ({:?}): alpha {} at ({x}, {y})",
            o.hider,
            p[3]
        );
        assert!(
            !z.is_nan() && z > 0.0,
            "{what} ({:?}): depth {z} at ({x}, {y})",
            o.hider
        );
        assert!(
            z.is_finite() || p[3] < 1.0,
            "{what} ({:?}): infinite depth at ({x}, {y}) where alpha is {}",
            o.hider,
            p[3]
        );
    }
}

/// sRGB PSNR of `a` against `b` (dB).
pub fn psnr(a: &Out, b: &Out) -> f64 {
    super::psnr_srgb(&a.rgba, &b.rgba)
}

/// Largest difference of any channel (RGBA, linear) between two renders.
pub fn max_diff(a: &Out, b: &Out) -> f32 {
    a.rgba
        .iter()
        .zip(&b.rgba)
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0, f32::max)
}

/// Renders `scene` in every hider, checks each for NaN and infinity, and prints
/// (and asserts) each hider's PSNR against the reference hider's render. Returns
/// the renders, reference first.
pub fn all_hiders(what: &str, scene: &Scene, min_psnr: f64) -> Vec<Out> {
    let outs: Vec<Out> = HIDERS.iter().map(|&h| render_with(scene, h)).collect();
    for o in &outs {
        check_finite(what, o);
    }
    let mut line = format!("{what}: vs the reference hider");
    for o in &outs[1..] {
        let p = psnr(o, &outs[0]);
        line += &format!(", {:?} {:.2} dB", o.hider, p);
    }
    eprintln!("{line}");
    for o in &outs[1..] {
        let p = psnr(o, &outs[0]);
        assert!(
            p >= min_psnr,
            "{what}: {:?} at {p:.2} dB against the reference (want ≥ {min_psnr})",
            o.hider
        );
    }
    outs
}

/// Fraction of pixels with full coverage.
pub fn covered(o: &Out) -> f64 {
    o.rgba.iter().filter(|p| p[3] >= 1.0).count() as f64 / o.rgba.len().max(1) as f64
}

/// A stress scene from its parts: `[image]` keys, the `[camera]` table's keys and
/// the rest (objects, extra lights and materials). Lights: an ambient, a distant
/// and a point light; materials "red" and "green" (matte) and "clay" (plastic).
/// Relative file names resolve against the repository root.
pub fn scene(image: &str, camera: &str, rest: &str) -> Scene {
    let text = format!(
        r#"[image]
{image}
[camera]
{camera}
[[light]]
type = "ambient"
intensity = 0.1
[[light]]
type = "distant"
direction = [-0.3, -1.0, -0.5]
intensity = 0.7
[[light]]
type = "point"
position = [3.0, 4.0, 5.0]
intensity = 0.4
[[material]]
name = "red"
shader = "matte"
color = [0.9, 0.1, 0.1]
[[material]]
name = "green"
shader = "matte"
color = [0.1, 0.9, 0.1]
[[material]]
name = "clay"
shader = "plastic"
color = [0.6, 0.6, 0.8]
ks = 0.5
roughness = 0.2
{rest}
"#
    );
    let root = super::root();
    Scene::from_toml_str(&root.join("stress.toml"), &text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// A polygon object (TOML) of `material` through `vertices`.
pub fn polygon(material: &str, vertices: &[[f64; 3]]) -> String {
    let v: Vec<String> = vertices
        .iter()
        .map(|p| format!("[{:?}, {:?}, {:?}]", p[0], p[1], p[2]))
        .collect();
    format!(
        "[[object]]\ntype = \"polygon\"\nmaterial = \"{material}\"\nvertices = [{}]\n",
        v.join(", ")
    )
}

/// The fraction of `o`'s fully covered pixels whose colour is mostly red (the
/// red channel above the green one).
pub fn red_fraction(o: &Out) -> f64 {
    let px: Vec<&[f32; 4]> = o.rgba.iter().filter(|p| p[3] >= 1.0).collect();
    px.iter().filter(|p| p[0] > p[1]).count() as f64 / px.len().max(1) as f64
}
