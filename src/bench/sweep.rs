//! The reference scenes of the bench and the settings swept on each.
//!
//! Every scene is rendered at its own resolution (the quick set shrinks it), first
//! with its defaults, then with one setting moved at a time — hider × samples on a
//! grid, plus shading rate, flatness, reconstruction filter, coverage mode and
//! texture filter where the scene has what they act on. The reference of a scene
//! is a converged render of the same scene and reconstruction filter (see
//! [`super::reference`]).

use crate::filter::FilterKind;
use crate::overrides::Overrides;
use crate::scene::HiderKind;

/// A scene of the bench.
#[derive(Clone, Debug)]
pub struct BenchScene {
    /// Short name (file names, tables).
    pub name: &'static str,
    /// The scene file, relative to the repository root.
    pub file: &'static str,
    /// Resolution of every render of the scene.
    pub size: (u32, u32),
    /// Samples per pixel of the reference.
    pub reference_samples: u32,
    /// Whether the scene's look-ups are textures (the texture-filter sweep applies,
    /// and the reference point-samples them).
    pub textured: bool,
    pub settings: Vec<Setting>,
}

/// One point of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    pub overrides: Overrides,
    /// The filter of every texture look-up (`None`: the scene's own).
    pub texture_filter: Option<&'static str>,
}

impl Setting {
    /// The scene as it is (its defaults).
    pub fn default_of_scene() -> Setting {
        Setting {
            overrides: Overrides::default(),
            texture_filter: None,
        }
    }

    fn with(f: impl FnOnce(&mut Overrides)) -> Setting {
        let mut s = Setting::default_of_scene();
        f(&mut s.overrides);
        s
    }

    pub fn is_scene_default(&self) -> bool {
        *self == Setting::default_of_scene()
    }
}

const HIDERS: [HiderKind; 3] = [HiderKind::Scanline, HiderKind::Reyes, HiderKind::Reference];

/// hider × samples.
fn grid(samples: &[u32], out: &mut Vec<Setting>) {
    for h in HIDERS {
        for &n in samples {
            out.push(Setting::with(|o| {
                o.hider = Some(h);
                o.samples = Some(n);
            }));
        }
    }
}

/// Flatness `f` for the scan-line hider (the one that subdivides patches to a
/// flatness; a scene's default hider may be another).
fn flat(f: f32) -> Setting {
    Setting::with(|o| {
        o.hider = Some(HiderKind::Scanline);
        o.flatness = Some(f);
    })
}

fn rates(hider: HiderKind, samples: u32, rates: &[f32], out: &mut Vec<Setting>) {
    for &r in rates {
        out.push(Setting::with(|o| {
            o.hider = Some(hider);
            o.samples = Some(samples);
            o.shading_rate = Some(r);
        }));
    }
}

fn filters(samples: u32, list: &[(FilterKind, f32)], out: &mut Vec<Setting>) {
    for &(f, w) in list {
        out.push(Setting::with(|o| {
            o.samples = Some(samples);
            o.filter = Some(f);
            o.filter_width = Some(w);
        }));
    }
}

fn exact(samples: &[u32], out: &mut Vec<Setting>) {
    for &n in samples {
        out.push(Setting::with(|o| {
            o.hider = Some(HiderKind::Scanline);
            o.samples = Some(n);
            o.exact_coverage = Some(true);
        }));
    }
}

/// The scene's defaults first, then the sweep. (Settings that come to the same
/// render — a grid point equal to the defaults — are merged once resolved against
/// the scene, in [`super::run`].)
fn dedup(mut v: Vec<Setting>) -> Vec<Setting> {
    v.insert(0, Setting::default_of_scene());
    v
}

/// The default set (`quick`: the CI-sized one, tiny images and few settings).
pub fn scenes(quick: bool) -> Vec<BenchScene> {
    let shrink = |(w, h): (u32, u32)| if quick { (w / 8, h / 8) } else { (w, h) };
    let mut out = Vec::new();

    let mut s = Vec::new();
    if quick {
        grid(&[1, 4], &mut s);
        filters(4, &[(FilterKind::Box, 1.0)], &mut s);
        exact(&[4], &mut s);
    } else {
        grid(&[1, 4, 16, 64], &mut s);
        rates(HiderKind::Scanline, 4, &[0.25], &mut s);
        rates(HiderKind::Scanline, 16, &[0.25], &mut s);
        rates(HiderKind::Reyes, 4, &[0.25, 4.0], &mut s);
        rates(HiderKind::Reyes, 16, &[0.25, 4.0], &mut s);
        exact(&[1, 4, 16], &mut s);
        let f = [
            (FilterKind::Box, 1.0),
            (FilterKind::Triangle, 2.0),
            (FilterKind::CatmullRom, 3.0),
            (FilterKind::Mitchell, 4.0),
        ];
        filters(4, &f, &mut s);
        filters(16, &f, &mut s);
    }
    out.push(BenchScene {
        name: "bunny",
        file: "scenes/bunny.toml",
        size: shrink((1024, 1024)),
        reference_samples: if quick { 64 } else { 256 },
        textured: false,
        settings: dedup(s),
    });

    let mut s = Vec::new();
    if quick {
        grid(&[4, 16], &mut s);
        s.push(flat(2.0));
    } else {
        grid(&[4, 16, 64], &mut s);
        for f in [2.0, 1.0, 0.25, 0.1] {
            s.push(flat(f));
        }
        rates(HiderKind::Scanline, 16, &[0.25], &mut s);
        rates(HiderKind::Reyes, 16, &[0.25, 4.0], &mut s);
        exact(&[4, 16], &mut s);
        filters(
            16,
            &[(FilterKind::Box, 1.0), (FilterKind::Mitchell, 4.0)],
            &mut s,
        );
    }
    out.push(BenchScene {
        name: "teapot",
        file: "scenes/teapot-patches.toml",
        size: shrink((800, 600)),
        reference_samples: if quick { 64 } else { 256 },
        textured: false,
        settings: dedup(s),
    });

    let mut s = Vec::new();
    let tex: &[&'static str] = if quick {
        &["point", "trilinear"]
    } else {
        &["point", "bilinear", "trilinear", "sat", "ewa"]
    };
    let spp: &[u32] = if quick { &[1, 4] } else { &[1, 4, 16] };
    for &t in tex {
        for &n in spp {
            let mut x = Setting::with(|o| o.samples = Some(n));
            x.texture_filter = Some(t);
            s.push(x);
        }
    }
    for &n in spp {
        s.push(Setting::with(|o| {
            o.hider = Some(HiderKind::Reyes);
            o.samples = Some(n);
        }));
    }
    s.push(Setting::with(|o| o.hider = Some(HiderKind::Reference)));
    out.push(BenchScene {
        name: "textured-plane",
        file: "scenes/textured-plane.toml",
        size: shrink((512, 256)),
        reference_samples: if quick { 256 } else { 1024 },
        textured: true,
        settings: dedup(s),
    });

    let mut s = Vec::new();
    if quick {
        grid(&[4], &mut s);
    } else {
        grid(&[4, 16, 64], &mut s);
        rates(HiderKind::Reyes, 16, &[0.25, 4.0], &mut s);
    }
    out.push(BenchScene {
        name: "showcase",
        file: "scenes/showcase.toml",
        size: shrink((960, 540)),
        reference_samples: if quick { 64 } else { 256 },
        textured: false,
        settings: dedup(s),
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scene_starts_with_its_defaults_once() {
        for quick in [false, true] {
            for s in scenes(quick) {
                assert!(s.settings[0].is_scene_default(), "{}", s.name);
                for (i, a) in s.settings.iter().enumerate() {
                    assert!(!s.settings[i + 1..].contains(a), "{}: {a:?} twice", s.name);
                }
            }
        }
    }
}
