//! Reyes acceptance 5 and 6 (release only): agreement with the triangle hiders, and
//! occlusion culling that saves shading without changing a bit.

mod common;

use scanrender::scene::HiderKind;
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

fn run(scene: &Scene) -> (MemorySink, Stats) {
    let mut sink = MemorySink::default();
    let st = render(scene, &RenderOptions::default(), &mut sink).unwrap();
    (sink, st)
}

fn with(mut s: Scene, hider: HiderKind) -> Scene {
    s.render.hider = hider;
    s
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn bunny_matches_reference_and_teapot_matches_scanline() {
    let mut bunny = Scene::load(&common::root().join("scenes/bunny.toml")).unwrap();
    bunny.image.width = 512;
    bunny.image.height = 512;
    bunny.image.samples = 64;
    let a = run(&with(bunny.clone(), HiderKind::Reyes)).0;
    let b = run(&with(bunny, HiderKind::Reference)).0;
    let p = common::psnr_srgb(&a.rgba, &b.rgba);
    eprintln!("bunny reyes vs reference (512², 64 spp): {p:.2} dB");
    assert!(p >= 40.0, "bunny reyes vs reference: {p:.2} dB");

    let mut tea = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    tea.image.width = 400;
    tea.image.height = 300;
    tea.image.samples = 64;
    let a = run(&with(tea.clone(), HiderKind::Reyes)).0;
    let b = run(&with(tea, HiderKind::Scanline)).0;
    let p = common::psnr_srgb(&a.rgba, &b.rgba);
    eprintln!("teapot reyes vs scanline (400×300, 64 spp): {p:.2} dB");
    assert!(p >= 35.0, "teapot reyes vs scanline: {p:.2} dB");
}

/// The teapot behind an opaque wall that hides its body, rim, lid, handle and bottom;
/// only the spout (beyond the wall's right edge) stays in view. The wall is as small
/// as that allows: its sides are where rays from the eye through the extremes of
/// those parts meet the plane z = 3.5 (handle x −1.845, body x 1.254, bottom
/// y 1.419, lid knob y 3.890), plus ≈ 0.05.
///
/// The wall is flat, matte and lit uniformly (distant lights), which is exactly where
/// a RenderMan user sets a coarse `Attribute "ShadingRate"`: it is shaded at rate 16
/// (micropolygons of 4 × 4 pixels) while the teapot keeps the scene's rate 1.
pub fn walled_teapot() -> Scene {
    let mut s = Scene::load(&common::root().join("scenes/teapot-patches.toml")).unwrap();
    s.render.hider = HiderKind::Reyes;
    common::add_wall(&mut s, (3.5, -1.9, 1.3, 1.38, 3.93), Some(16.0));
    s
}

/// Shaded micropolygons of a walled teapot with occlusion culling on and off, and of
/// its wall alone, also with culling on and off. (At rate 1 culling also skips a few
/// of the wall's own grids — ones whose bound, in every bucket it meets, only reaches
/// tiles that nearer parts of the wall already cover, so they could win no sample —
/// hence the teapot's share of each total is what is left after the wall's count
/// under the same setting.)
struct Culling {
    total_on: u64,
    total_off: u64,
    wall_on: u64,
    wall_off: u64,
}

impl Culling {
    fn measure(on: &Scene) -> Culling {
        let mut off = on.clone();
        off.render.occlusion_culling = false;
        let (a, sa) = run(on);
        let (b, sb) = run(&off);
        assert!(a.rgba == b.rgba && a.z == b.z, "culling changed the image");
        let wall = |s: &Scene| {
            let mut w = s.clone();
            w.objects.remove(0);
            run(&w).1.reyes_upolys_shaded
        };
        Culling {
            total_on: sa.reyes_upolys_shaded,
            total_off: sb.reyes_upolys_shaded,
            wall_on: wall(on),
            wall_off: wall(&off),
        }
    }
    fn teapot_on(&self) -> u64 {
        self.total_on - self.wall_on
    }
    fn teapot_off(&self) -> u64 {
        self.total_off - self.wall_off
    }
    fn total_drop(&self) -> f64 {
        1.0 - self.total_on as f64 / self.total_off as f64
    }
    fn teapot_drop(&self) -> f64 {
        1.0 - self.teapot_on() as f64 / self.teapot_off() as f64
    }
    /// The most culling can save in total: the wall is shaded either way.
    fn total_bound(&self) -> f64 {
        self.teapot_off() as f64 / self.total_off as f64
    }
    fn report(&self, what: &str) {
        eprintln!(
            "{what}: shaded micropolygons {} with culling, {} without (−{:.1} %); \
             wall {} ({} without culling); teapot {} vs {} (−{:.1} %); \
             at most −{:.1} % in total, the wall being shaded either way",
            self.total_on,
            self.total_off,
            100.0 * self.total_drop(),
            self.wall_on,
            self.wall_off,
            self.teapot_on(),
            self.teapot_off(),
            100.0 * self.teapot_drop(),
            100.0 * self.total_bound(),
        );
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn occlusion_culling_skips_hidden_grids_without_changing_the_image() {
    let coarse = walled_teapot();
    let mut fine = coarse.clone();
    fine.objects[1].shading_rate = None;
    let c = Culling::measure(&coarse);
    let f = Culling::measure(&fine);
    c.report("wall at shading rate 16");
    f.report("wall at shading rate 1 ");
    // What culling can save is the hidden part of the teapot. Everything hidden is
    // skipped, so the teapot's own shading drops by the hidden fraction of it,
    // whatever the wall's rate.
    for (m, rate) in [(&c, 16), (&f, 1)] {
        assert!(
            m.teapot_drop() >= 0.8,
            "wall at rate {rate}: teapot shading dropped only {:.1} %",
            100.0 * m.teapot_drop()
        );
    }
    // The scene total drops by at most teapot_off / (wall + teapot_off): the wall's
    // micropolygons are shaded either way, and a wall must cover the teapot's
    // silhouette to hide it. With the wall at the global rate 1, all of the
    // teapot's surfaces (front, back, inside of the rim) come to only ≈ 1.8× the
    // wall's micropolygons (253 k wall, 445 k teapot), so the total is bounded by
    // ≈ 64 % (measured ≈ 60 %): no culling can reach −80 % there, and this guards
    // the measured value.
    assert!(
        f.total_drop() >= 0.55,
        "wall at rate 1: total shading dropped only {:.1} %",
        100.0 * f.total_drop()
    );
    // At rate 16 the flat wall takes ≈ 1/14 of those micropolygons (19 k; 1/16 in
    // a single strip, but a 4-pixel micropolygon reaching two 16-row strips counts
    // in both), the bound rises to ≈ 96 % and the measured total drop (≈ 90 %)
    // clears −80 % as well.
    assert!(
        c.wall_off * 8 <= f.wall_off,
        "a wall at rate 16 shaded {} micropolygons, at rate 1 {}",
        c.wall_off,
        f.wall_off
    );
    assert!(
        c.total_drop() >= 0.8,
        "wall at rate 16: total shading dropped only {:.1} %",
        100.0 * c.total_drop()
    );
}
