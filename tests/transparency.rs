//! Issue 14, acceptance 3: semi-transparent surfaces in every hider — three
//! overlapping coloured quads against the analytic front-to-back composite, in
//! every order of the objects in the file; a semi-transparent teapot agreeing
//! between the scan-line and Reyes hiders.

mod common;

use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

/// (colour, opacity, z, [x0, x1, y0, y1]) of the three quads, nearest first.
const QUADS: [([f32; 3], f32, f32, [f32; 4]); 3] = [
    ([1.0, 0.0, 0.0], 0.3, 1.0, [-2.0, 1.0, -2.0, 1.0]),
    ([0.0, 1.0, 0.0], 0.5, 0.0, [-1.0, 1.5, -1.5, 1.5]),
    ([0.2, 0.4, 1.0], 0.7, -1.0, [-1.5, 2.0, -1.0, 2.0]),
];

const EYE_Z: f32 = 10.0;
const SIZE: u32 = 96;
const FOV: f32 = 30.0;

fn quads_scene(order: &[usize]) -> String {
    let mut s = format!(
        "[image]\nwidth = {SIZE}\nheight = {SIZE}\nsamples = 4\nfilter = \"box\"\nfilter_width = 1.0\nbackground = [0.1, 0.1, 0.1]\n\n[camera]\neye = [0.0, 0.0, {EYE_Z}]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = {FOV}\n\n"
    );
    for (i, (c, o, _, _)) in QUADS.iter().enumerate() {
        s += &format!(
            "[[material]]\nname = \"m{i}\"\nshader = \"constant\"\ncolor = [{}, {}, {}]\nopacity = {o}\n\n",
            c[0], c[1], c[2]
        );
    }
    for &i in order {
        let (_, _, z, [x0, x1, y0, y1]) = QUADS[i];
        s += &format!(
            "[[object]]\ntype = \"polygon\"\nvertices = [[{x0}, {y0}, {z}], [{x1}, {y0}, {z}], [{x1}, {y1}, {z}], [{x0}, {y1}, {z}]]\nmaterial = \"m{i}\"\n\n"
        );
    }
    s
}

/// The raster interval [lo, hi] a world interval at depth z projects to.
fn raster(a: f32, b: f32, z: f32, flip: bool) -> (f64, f64) {
    let s = f64::from(SIZE) * 0.5 / (f64::from(FOV).to_radians() * 0.5).tan();
    let d = f64::from(EYE_Z - z);
    let map = |v: f32| {
        let t = s * f64::from(v) / d;
        f64::from(SIZE) * 0.5 + if flip { -t } else { t }
    };
    let (p, q) = (map(a), map(b));
    (p.min(q), p.max(q))
}

/// The analytic composite at pixel (px, py), or `None` for pixels within 1.5
/// pixels of a quad's edge (the box filter then mixes coverage).
fn expected(px: u32, py: u32) -> Option<[f32; 3]> {
    let (cx, cy) = (f64::from(px) + 0.5, f64::from(py) + 0.5);
    let mut col = [0f32; 3];
    let mut t = 1f32;
    for (c, o, z, [x0, x1, y0, y1]) in QUADS {
        let (ax, bx) = raster(x0, x1, z, false);
        let (ay, by) = raster(y0, y1, z, true);
        let near = |v: f64, e: f64| (v - e).abs() < 1.5;
        if near(cx, ax) || near(cx, bx) || near(cy, ay) || near(cy, by) {
            return None;
        }
        if cx > ax && cx < bx && cy > ay && cy < by {
            // Premultiplied Ci = Os·Cs, front to back (Foley Eq. 16.26).
            for k in 0..3 {
                col[k] += t * o * c[k];
            }
            t *= 1.0 - o;
        }
    }
    for v in &mut col {
        *v += t * 0.1;
    }
    Some(col)
}

fn orders() -> Vec<[usize; 3]> {
    let mut v = Vec::new();
    for a in 0..3 {
        for b in 0..3 {
            for c in 0..3 {
                if a != b && b != c && a != c {
                    v.push([a, b, c]);
                }
            }
        }
    }
    v
}

#[test]
fn three_quads_match_the_analytic_composite_in_every_hider_and_order() {
    let dir = tempfile::tempdir().unwrap();
    for order in orders() {
        let path = common::write(dir.path(), "quads.toml", &quads_scene(&order));
        for hider in [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes] {
            let mut scene = Scene::load(&path).unwrap();
            scene.render.hider = hider;
            let mut sink = MemorySink::default();
            render(&scene, &RenderOptions::default(), &mut sink).unwrap();
            let (mut checked, mut worst) = (0, 0f32);
            for py in 0..SIZE {
                for px in 0..SIZE {
                    let Some(want) = expected(px, py) else {
                        continue;
                    };
                    let got = sink.rgba[(py * SIZE + px) as usize];
                    for k in 0..3 {
                        worst = worst.max((got[k] - want[k]).abs());
                    }
                    checked += 1;
                }
            }
            assert!(checked > SIZE * SIZE / 2, "{checked} pixels checked");
            assert!(
                worst <= 1.0 / 255.0,
                "{hider:?}, objects in order {order:?}: off by {worst} (> 1/255)"
            );
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn semi_transparent_teapot_agrees_between_scanline_and_reyes() {
    let mut s = Scene::load(&common::root().join("scenes/teapot.toml")).unwrap();
    s.image.width = 320;
    s.image.height = 240;
    s.image.samples = 64;
    let pot = s
        .materials
        .iter()
        .position(|m| m.name == "porcelain")
        .unwrap();
    s.materials[pot].opacity = glam::Vec3::new(0.4, 0.5, 0.6);
    let mut out = Vec::new();
    for hider in [HiderKind::Scanline, HiderKind::Reyes] {
        s.render.hider = hider;
        let mut sink = MemorySink::default();
        render(&s, &RenderOptions::default(), &mut sink).unwrap();
        out.push(sink.rgba);
    }
    let p = common::psnr_srgb(&out[0], &out[1]);
    eprintln!("semi-transparent teapot, scanline vs reyes (320×240, 64 spp): {p:.2} dB");
    assert!(p >= 40.0, "{p:.2} dB");
}
