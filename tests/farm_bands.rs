//! Farm rendering (issue 17): `render --band K/N` parts merged with `merge` are the
//! one-process render byte for byte, PNG and EXR, scan-line and Reyes; part sets
//! with a gap, an overlap or a foreign part, and bad bands, are refused (exit 2)
//! with nothing written under the output name.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// Renders `scene` in one process (`-o full.EXT`) and as `n` band parts, merges the
/// parts, and checks the merged files equal the one-process ones.
fn bands_equal_one_process(dir: &Path, scene: &Path, n: u32, extra: &[&str]) {
    let parts: Vec<PathBuf> = (0..n)
        .map(|k| {
            let p = dir.join(format!("part{k}.exr"));
            let band = format!("{k}/{n}");
            let mut args = vec!["--quiet", "--band", &band];
            args.extend_from_slice(extra);
            let o = render_cli(scene, &p, &args);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            p
        })
        .collect();
    for ext in ["png", "exr"] {
        let full = dir.join(format!("full.{ext}"));
        let mut args = vec!["--quiet"];
        args.extend_from_slice(extra);
        let o = render_cli(scene, &full, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let merged = dir.join(format!("merged.{ext}"));
        let o = merge(&merged, &parts);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (a, b) = (
            std::fs::read(&full).unwrap(),
            std::fs::read(&merged).unwrap(),
        );
        assert!(
            a == b,
            "{ext} {extra:?}: merged file differs from the one-process render"
        );
    }
}

fn merge(out: &Path, parts: &[PathBuf]) -> std::process::Output {
    let mut args = vec!["merge", "-o", out.to_str().unwrap()];
    args.extend(parts.iter().map(|p| p.to_str().unwrap()));
    scanrender(&args)
}

#[test]
fn seven_bands_scanline() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("scenes/bunny.toml");
    // 9 strips of 8 rows shared among 7 bands: some bands get two strips; the
    // last strip is short.
    bands_equal_one_process(
        dir.path(),
        &scene,
        7,
        &["--width", "97", "--height", "70", "--strip-height", "8"],
    );
}

#[test]
fn seven_bands_reyes_in_a_crop() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("scenes/teapot-patches.toml");
    bands_equal_one_process(
        dir.path(),
        &scene,
        7,
        &[
            "--hider",
            "reyes",
            "--width",
            "120",
            "--height",
            "90",
            "--samples",
            "4",
            "--strip-height",
            "6",
            "--crop",
            "10,110,5,80",
        ],
    );
}

/// Three parts of a 3-band render of the square scene, and one foreign part.
fn part_set(dir: &Path) -> (Vec<PathBuf>, PathBuf) {
    let scene = write(dir, "scene.toml", &square_scene(""));
    let band = |k: u32, extra: &[&str], name: &str| {
        let p = dir.join(name);
        let b = format!("{k}/3");
        let mut args = vec!["--quiet", "--strip-height", "4", "--band", &b];
        args.extend_from_slice(extra);
        let o = render_cli(&scene, &p, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        p
    };
    let parts = (0..3).map(|k| band(k, &[], &format!("p{k}.exr"))).collect();
    // Band 1 of the same scene with another seed: a part of another render.
    let foreign = band(1, &["--seed", "9"], "foreign.exr");
    (parts, foreign)
}

#[test]
fn merge_refuses_gaps_overlaps_and_foreign_parts() {
    let dir = tempfile::tempdir().unwrap();
    let (p, foreign) = part_set(dir.path());
    for ext in ["png", "exr"] {
        let out = dir.path().join(format!("out.{ext}"));
        let o = merge(&out, &[p[0].clone(), p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "gap: band 1/3");
        let o = merge(
            &out,
            &[p[0].clone(), p[1].clone(), p[1].clone(), p[2].clone()],
        );
        assert_refused(dir.path(), &out, &o, "overlap: band 1/3");
        let o = merge(&out, &[p[0].clone(), foreign.clone(), p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "scene or settings differ");
        // Band 1 of another scene of the same size and settings.
        let other = write(
            dir.path(),
            "other.toml",
            &square_scene("").replace("0.25]", "0.3]"),
        );
        let alien = dir.path().join("alien.exr");
        let r = render_cli(
            &other,
            &alien,
            &["--quiet", "--strip-height", "4", "--band", "1/3"],
        );
        assert!(r.status.success());
        let o = merge(&out, &[p[0].clone(), alien, p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "scene or settings differ");
        // A part of a render split into another number of bands.
        let scene = dir.path().join("scene.toml");
        let two = dir.path().join("two.exr");
        let r = render_cli(
            &scene,
            &two,
            &["--quiet", "--strip-height", "4", "--band", "1/2"],
        );
        assert!(r.status.success());
        let o = merge(&out, &[p[0].clone(), two, p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "number of bands differ");
        // Not a part at all: a plain render, and a truncated part.
        let plain = dir.path().join("plain.exr");
        assert!(render_cli(&scene, &plain, &["--quiet"]).status.success());
        let o = merge(&out, &[p[0].clone(), plain, p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "not a band part");
        let cut = dir.path().join("cut.exr");
        let bytes = std::fs::read(&p[1]).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() - 40]).unwrap();
        let o = merge(&out, &[p[0].clone(), cut, p[2].clone()]);
        assert_refused(dir.path(), &out, &o, "cut.exr");
        // The complete set merges.
        let o = merge(&out, &p);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn bad_bands_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", &square_scene(""));
    let out = dir.path().join("part.exr");
    for (band, says) in [
        ("3/3", "band index K must be below N = 3"),
        ("0/0", "N must be at least 1"),
        ("7", "--band wants K/N"),
        ("-1/4", "--band wants K/N"),
        // 24 rows in strips of 16: two strips, so at most two bands.
        ("0/3", "only 2 strips"),
    ] {
        let arg = format!("--band={band}");
        let o = render_cli(&scene, &out, &["--quiet", &arg]);
        assert_refused(dir.path(), &out, &o, says);
    }
    let png = dir.path().join("part.png");
    let o = render_cli(&scene, &png, &["--quiet", "--band", "0/2"]);
    assert_refused(dir.path(), &png, &o, "must be .exr");
    let o = render_cli(&scene, &out, &["--quiet", "--band", "0/2", "--exr-half"]);
    assert_refused(dir.path(), &out, &o, "without --exr-half");
    assert_eq!(files_in(dir.path()), ["scene.toml"]);
}

/// The fingerprint covers the contents of a referenced OBJ file, not just its name:
/// a part rendered after the mesh changed does not merge with parts from before.
#[test]
fn a_changed_obj_file_makes_a_foreign_part() {
    let dir = tempfile::tempdir().unwrap();
    let obj = |z: &str| format!("v -1 -1 {z}\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n");
    write(dir.path(), "tri.obj", &obj("0"));
    let scene = write(
        dir.path(),
        "scene.toml",
        &square_scene("").replace(
            "type = \"polygon\"\nvertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]",
            "type = \"mesh\"\nfile = \"tri.obj\"",
        ),
    );
    let band = |k: u32, name: &str| {
        let p = dir.path().join(name);
        let b = format!("{k}/2");
        let o = render_cli(
            &scene,
            &p,
            &["--quiet", "--strip-height", "8", "--band", &b],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        p
    };
    let p0 = band(0, "p0.exr");
    write(dir.path(), "tri.obj", &obj("0.5"));
    let p1 = band(1, "p1.exr");
    let out = dir.path().join("out.png");
    let o = merge(&out, &[p0, p1]);
    assert_refused(dir.path(), &out, &o, "scene or settings differ");
}
