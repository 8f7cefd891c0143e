//! PNG and EXR files from the CLI: exact constant colours, bit depths, channels,
//! and the write-to-partial-then-rename discipline.

mod common;

use common::*;

fn render_ok(
    scene_text: &str,
    out_name: &str,
    extra: &[&str],
) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", scene_text);
    let out = dir.path().join(out_name);
    let mut args = vec!["--quiet"];
    args.extend_from_slice(extra);
    let o = render_cli(&scene, &out, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dir.path().join(format!("{out_name}.partial")).exists());
    (dir, out)
}

#[test]
fn constant_white_is_exactly_255_where_covered() {
    let (_d, out) = render_ok(&square_scene(""), "sq.png", &[]);
    let img = image::open(&out).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (32, 24));
    // The square spans about ±5.5 px around the centre (fov 40 at distance 5): the
    // middle pixels are fully covered, even under the 2-px gaussian.
    for y in 9..15 {
        for x in 13..19 {
            assert_eq!(img.get_pixel(x, y).0, [255, 255, 255], "({x},{y})");
        }
    }
    // Corners see only the background: sRGB(0.25) = 137.
    assert_eq!(img.get_pixel(0, 0).0, [0, 0, 137]);
    assert_eq!(img.get_pixel(31, 23).0, [0, 0, 137]);
}

#[test]
fn sixteen_bit_png_and_alpha() {
    let (_d, out) = render_ok(
        &square_scene(""),
        "sq16.png",
        &["--bit-depth", "16", "--alpha"],
    );
    let img = image::open(&out).unwrap().to_rgba16();
    assert_eq!(img.get_pixel(16, 12).0, [65535, 65535, 65535, 65535]);
    assert_eq!(img.get_pixel(0, 0).0[3], 0);
}

#[test]
fn exr_has_rgba_and_z() {
    use exr::prelude::*;
    let (_d, out) = render_ok(&square_scene(""), "sq.exr", &[]);
    let img = read_all_flat_layers_from_file(&out).unwrap();
    let layer = &img.layer_data[0];
    assert_eq!(layer.size, Vec2(32, 24));
    let names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    assert_eq!(names, ["A", "B", "G", "R", "Z"]);
    let at = |ch: usize, x: usize, y: usize| {
        layer.channel_data.list[ch]
            .sample_data
            .value_by_flat_index(y * 32 + x)
            .to_f32()
    };
    assert_eq!(at(3, 16, 12), 1.0); // R, covered
    assert_eq!(at(0, 16, 12), 1.0); // A
    assert!(
        (at(4, 16, 12) - 5.0).abs() < 1e-4,
        "Z is the camera distance: {}",
        at(4, 16, 12)
    );
    assert_eq!(at(0, 0, 0), 0.0);
    assert!(at(4, 0, 0).is_infinite());
    assert_eq!(at(1, 0, 0), 0.25); // B of the background, linear
}

#[test]
fn exr_half_keeps_float_z() {
    use exr::prelude::*;
    let (_d, out) = render_ok(&square_scene(""), "h.exr", &["--exr-half"]);
    let img = read_all_flat_layers_from_file(&out).unwrap();
    let types: Vec<&str> = img.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| match c.sample_data {
            FlatSamples::F16(_) => "f16",
            FlatSamples::F32(_) => "f32",
            FlatSamples::U32(_) => "u32",
        })
        .collect();
    assert_eq!(types, ["f16", "f16", "f16", "f16", "f32"]);
}

#[test]
fn failed_write_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", &square_scene(""));
    let out = dir.path().join("no/such/dir/out.png");
    let o = render_cli(&scene, &out, &["--quiet"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(files_in(dir.path()), ["scene.toml"]);
}

#[test]
fn stats_report_stages_and_counts() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", &square_scene(""));
    let out = dir.path().join("o.png");
    let o = render_cli(&scene, &out, &["--stats"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success());
    for key in [
        "hide",
        "shade",
        "filter",
        "write",
        "samples covered",
        "triangles",
    ] {
        assert!(err.contains(key), "{key} missing from: {err}");
    }
}
