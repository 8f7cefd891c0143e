//! The skip audit (`--stats`, section "skipped"): each kind of work a render does
//! only when the scene or the output needs it has a counter, and each test shows
//! it at zero where the work is not needed — and above zero where it is, so the
//! counter can fail.

mod common;

use std::path::Path;

use common::*;
use scanrender::scene::HiderKind;
use scanrender::sink::{exr::ExrCompression, exr::ExrSink, png::PngSink, MemorySink, Sink};
use scanrender::{render, RenderOptions, Scene, Stats};

const HIDERS: [HiderKind; 3] = [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes];

fn scene(text: &str, hider: HiderKind) -> Scene {
    let mut s = Scene::from_toml_str(&root().join("t.toml"), text).unwrap();
    s.render.hider = hider;
    s
}

fn run_into(s: &Scene, sink: &mut dyn Sink) -> Stats {
    render(s, &RenderOptions::default(), sink).unwrap()
}

fn run(text: &str, hider: HiderKind) -> Stats {
    run_into(&scene(text, hider), &mut MemorySink::default())
}

/// A lit plastic square (reads N, P, I; no texture coordinates).
fn lit(extra: &str) -> String {
    square_scene(&format!(
        "[[light]]\ntype = \"distant\"\ndirection = [0, 0, -1]\n{extra}"
    ))
    .replace("shader = \"constant\"", "shader = \"plastic\"")
}

#[test]
fn depth_is_not_interpolated_for_png() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene(&lit(""), HiderKind::Scanline);
    let png = run_into(&s, &mut PngSink::new(&dir.path().join("a.png"), 8, false));
    assert_eq!(png.depth_samples, 0, "PNG keeps no depth");
    assert!(png.samples_covered > 0);
    let exr = run_into(
        &s,
        &mut ExrSink::new(&dir.path().join("a.exr"), false, ExrCompression::Rle),
    );
    assert!(exr.depth_samples > 0, "EXR keeps Z");
    // Exact coverage composites depth only for an output that keeps it, too.
    let mut e = s.clone();
    e.render.exact_coverage = true;
    let png = run_into(&e, &mut PngSink::new(&dir.path().join("e.png"), 8, false));
    assert_eq!(png.depth_samples, 0);
    let exr = run_into(
        &e,
        &mut ExrSink::new(&dir.path().join("e.exr"), false, ExrCompression::Rle),
    );
    assert!(exr.depth_samples > 0);
    eprintln!("depth samples: PNG 0, EXR {}", exr.depth_samples);
}

#[test]
fn texture_coordinates_are_interpolated_only_when_read() {
    let checker = lit("").replace("shader = \"plastic\"", "shader = \"checker\"");
    for h in HIDERS {
        let plain = run(&lit(""), h);
        assert!(plain.points_shaded > 0, "{h:?}");
        assert_eq!(plain.st_points, 0, "{h:?}: plastic reads no (s, t)");
        let tex = run(&checker, h);
        assert!(tex.st_points > 0, "{h:?}: the checker reads (s, t)");
        eprintln!("{h:?}: (s,t) points plastic 0, checker {}", tex.st_points);
    }
}

#[test]
fn a_light_that_cannot_reach_is_not_evaluated() {
    // A spot light behind the square, aimed away from it (far enough that a
    // chunk's bounding sphere clears the cone: lights.rs culls by sphere).
    let away = lit(
        "[[light]]\nname = \"away\"\ntype = \"spot\"\nposition = [0, 0, -5]\ndirection = [0, 0, -1]\ncone_deg = 20.0\n",
    );
    for h in HIDERS {
        let st = run(&away, h);
        let l = st
            .shading
            .lights
            .iter()
            .find(|l| l.name.starts_with("away"))
            .unwrap();
        assert_eq!(l.evaluated, 0, "{h:?}");
        assert!(l.skipped > 0, "{h:?}");
        // Turned to face the square, it is evaluated.
        let st = run(
            &away.replace(
                "position = [0, 0, -5]\ndirection = [0, 0, -1]",
                "position = [0, 0, 3]\ndirection = [0, 0, -1]",
            ),
            h,
        );
        let l = st
            .shading
            .lights
            .iter()
            .find(|l| l.name.starts_with("away"))
            .unwrap();
        assert!(l.evaluated > 0, "{h:?}");
    }
}

fn textured(dir: &Path, used: bool) -> String {
    image::RgbImage::from_pixel(8, 8, image::Rgb([200, 30, 30]))
        .save(dir.join("t.png"))
        .unwrap();
    let text = square_scene(
        "[[material]]\nname = \"painted\"\nshader = \"paintedplastic\"\ntexturename = \"t.png\"\n",
    );
    if used {
        text.replace("material = \"white\"", "material = \"painted\"")
    } else {
        text
    }
}

#[test]
fn a_texture_no_shaded_point_reads_is_not_opened() {
    let dir = tempfile::tempdir().unwrap();
    for h in HIDERS {
        for used in [false, true] {
            let text = textured(dir.path(), used);
            let mut s = Scene::from_toml_str(&dir.path().join("s.toml"), &text).unwrap();
            s.render.hider = h;
            let st = run_into(&s, &mut MemorySink::default());
            assert_eq!(st.textures_referenced, 1, "{h:?}");
            assert_eq!(st.textures_opened, u64::from(used), "{h:?} used = {used}");
        }
    }
}

#[test]
fn opaque_scenes_skip_the_transparency_machinery() {
    let st = run(&lit(""), HiderKind::Reyes);
    assert!(st.reyes_grids > 0);
    assert_eq!(st.transparent_grids, 0);
    assert_eq!(st.transparent_fragments, 0);
    let glass = lit("").replace(
        "shader = \"plastic\"",
        "shader = \"plastic\"\nopacity = 0.5",
    );
    let st = run(&glass, HiderKind::Reyes);
    assert!(st.transparent_grids > 0 && st.transparent_fragments > 0);
    eprintln!(
        "transparent grids/fragments: opaque 0/0, opacity 0.5 {}/{}",
        st.transparent_grids, st.transparent_fragments
    );
}

#[test]
fn shadow_maps_are_built_only_for_lights_that_cast_shadows() {
    for hider in [HiderKind::Scanline, HiderKind::Reyes] {
        let st = run(&lit(""), hider);
        assert_eq!(st.shadows.maps, 0, "{hider:?}");
        assert_eq!(st.shadows.bvh_triangles, 0, "{hider:?}");
        let shadowed = lit("shadows = true\nshadow_resolution = 64\n");
        let st = run(&shadowed, hider);
        assert!(st.shadows.maps > 0, "{hider:?}");
        eprintln!(
            "{hider:?}: shadow maps 0 without, {} with a shadowing light",
            st.shadows.maps
        );
    }
}

#[test]
fn stats_print_the_skipped_section() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.toml", &lit(""));
    let o = render_cli(&path, &dir.path().join("o.png"), &["--stats", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for line in [
        "skipped (work a render does only when the scene or the output needs it):",
        "  depth samples                   0",
        "  (s,t) points                    0",
        "  textures opened                 0",
        "  transparent grids               0",
        "  transparent frags               0",
        "  shadow maps                     0",
    ] {
        assert!(err.contains(line), "no \"{line}\" in:\n{err}");
    }
}
