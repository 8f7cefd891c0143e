//! Hostile input (issue 11): for each class of failure found, scenes built to
//! provoke it. Every render runs the binary on one thread under a 1.5 GB
//! address-space limit and a 30 s deadline, in all three hiders, and must end in
//! exit 0 with finite pixels or exit 2 with `file:line`, leaving no `.partial`.
//! Class 6 (write errors) must exit 1 with no file; class 8 (signals) must leave no
//! `.partial`.

mod common;

use common::*;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const HIDERS: [&str; 3] = ["scanline", "reference", "reyes"];
const ADDRESS_SPACE: libc::rlim_t = 1_500_000_000;
const DEADLINE: Duration = Duration::from_secs(30);

/// Runs `scanrender render` with `args` under the address-space limit (and, with
/// `fsize`, a file-size limit with SIGXFSZ ignored, so writes fail with EFBIG),
/// killing it at the deadline.
fn run_limited(args: &[&str], fsize: Option<libc::rlim_t>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_scanrender"));
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    // SAFETY: only async-signal-safe calls (setrlimit, signal) between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let lim = |r, v| {
                let l = libc::rlimit {
                    rlim_cur: v,
                    rlim_max: v,
                };
                if libc::setrlimit(r, &l) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            };
            lim(libc::RLIMIT_AS, ADDRESS_SPACE)?;
            if let Some(f) = fsize {
                lim(libc::RLIMIT_FSIZE, f)?;
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().expect("run scanrender");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "{args:?} did not finish within {DEADLINE:?}; stderr: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A scene directory: `scene.toml` and the files beside it.
struct Case {
    dir: tempfile::TempDir,
    scene: PathBuf,
}

fn case(scene: &str, files: &[(&str, &[u8])]) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = write(dir.path(), "scene.toml", scene);
    for (name, bytes) in files {
        std::fs::write(dir.path().join(name), bytes).unwrap();
    }
    Case {
        dir,
        scene: scene_path,
    }
}

/// What a hostile scene may do: succeed with finite pixels, or fail as bad input
/// at a `file:line`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    /// Exit 0 with finite pixels.
    Renders,
    /// Exit 2 with `FILE:LINE:` (the file's name) and the message fragment.
    Fails(&'static str, usize, &'static str),
}

/// Renders the case to EXR in every hider under the limits and checks `expect`.
/// Returns the runs' stderr, by hider.
fn check(c: &Case, expect: Expect, extra: &[&str]) -> Vec<String> {
    let mut all = Vec::new();
    for hider in HIDERS {
        let out = c.dir.path().join("out.exr");
        let mut args = vec![
            "render",
            c.scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--threads",
            "1",
            "--hider",
            hider,
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let o = run_limited(&args, None);
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!stderr.contains("panicked"), "{hider}: {stderr}");
        let partial = c.dir.path().join("out.exr.partial");
        assert!(!partial.exists(), "{hider}: .partial left behind");
        match expect {
            Expect::Renders => {
                assert_eq!(o.status.code(), Some(0), "{hider}: {stderr}");
                assert_finite_exr(&out, hider);
                std::fs::remove_file(&out).unwrap();
            }
            Expect::Fails(file, line, msg) => {
                assert_eq!(o.status.code(), Some(2), "{hider}: {stderr}");
                let want = format!("{file}:{line}: ");
                assert!(
                    stderr.contains(&want),
                    "{hider}: expected `{want}` in {stderr}"
                );
                assert!(
                    stderr.contains(msg),
                    "{hider}: expected `{msg}` in {stderr}"
                );
                assert!(!out.exists(), "{hider}: output written");
            }
        }
        all.push(stderr);
    }
    all
}

fn assert_finite_exr(path: &Path, hider: &str) {
    use exr::prelude::*;
    let img = read_all_flat_layers_from_file(path).unwrap();
    let layer = &img.layer_data[0];
    // A, B, G, R must be finite; Z is +inf where nothing was hit, by design.
    for ch in &layer.channel_data.list[..4] {
        let n = layer.size.area();
        for i in 0..n {
            let v = ch.sample_data.value_by_flat_index(i).to_f32();
            assert!(
                v.is_finite(),
                "{hider}: channel {} pixel {i} is {v}",
                ch.name
            );
        }
    }
}

/// A scene with `body` (objects, lights) after a camera at `eye` looking at
/// `look`, with a light so shading runs, at 48×32 and 4 samples.
fn scene(render: &str, camera: &str, body: &str) -> String {
    format!(
        "[image]\nwidth = 48\nheight = 32\nsamples = 4\n\n[render]\n{render}\n\n\
         [camera]\n{camera}\n\n[[light]]\ntype = \"distant\"\ndirection = [0.0, -1.0, -1.0]\n\n{body}"
    )
}

const CAM: &str = "eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]";

/// A 4×4 Bézier patch, gently curved, over [-1.5, 1.5]² in z = 0 (scaled by
/// `scale`), with control point `k` replaced by `far` if given.
fn bicubic(scale: f64, far: Option<(usize, [f64; 3])>) -> String {
    let mut pts = Vec::new();
    for v in 0..4 {
        for u in 0..4 {
            let p = [
                (u as f64 - 1.5) * scale,
                (v as f64 - 1.5) * scale,
                0.3 * ((u * v) % 3) as f64 * scale,
            ];
            pts.push(p);
        }
    }
    if let Some((k, p)) = far {
        pts[k] = p;
    }
    format!(
        "[[object]]\ntype = \"bicubic\"\npoints = {}\n",
        points(&pts)
    )
}

/// A TOML array of points, in exponent notation (exact for these values).
fn points(pts: &[[f64; 3]]) -> String {
    let list: Vec<String> = pts
        .iter()
        .map(|p| format!("[{:e}, {:e}, {:e}]", p[0], p[1], p[2]))
        .collect();
    format!("[{}]", list.join(", "))
}

fn teapot_object(transform: &str) -> String {
    format!("[[object]]\ntype = \"patches\"\nfile = \"teapot\"\ntransform = [{transform}]\n")
}

fn teapot_file() -> Vec<u8> {
    std::fs::read(root().join("scenes/data/teapot")).unwrap()
}

// ---- 1. Unbounded patch subdivision (scan-line and reference hiders) ----------

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class1_patch_through_or_near_the_eye() {
    let teapot = teapot_file();
    // The eye on a patch's surface (its centre), looking along it and across it.
    for look in ["[1.0, 0.0, 0.0]", "[0.0, 0.3, -1.0]", "[0.0, 0.0, 1.0]"] {
        let cam = format!("eye = [0.0, 0.0, 0.16875]\nlook_at = {look}\nnear = 0.0001");
        check(
            &case(&scene("", &cam, &bicubic(1.0, None)), &[]),
            Expect::Renders,
            &[],
        );
    }
    // Just outside the teapot's body, nearly touching it, with a tiny near plane.
    let cam = "eye = [1.5, 0.0, 1.0]\nlook_at = [0.0, 0.0, 1.0]\nnear = 1e-7";
    let tp = teapot_object("");
    check(
        &case(&scene("", cam, &tp), &[("teapot", &teapot)]),
        Expect::Renders,
        &[],
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class1_far_control_points_and_huge_scales() {
    for far in [
        (5, [1e19, -3e18, 2e19]),
        (5, [0.0, 0.0, 1e19]),
        (10, [0.3, 0.1, -1e19]),
        (0, [-1e19, -1e19, 0.0]),
    ] {
        check(
            &case(&scene("", CAM, &bicubic(1.0, Some(far))), &[]),
            Expect::Renders,
            &[],
        );
    }
    // Found by fuzzing: a patch-mesh control point at 3e38, whose unflat pieces
    // each covered the screen (minutes in the triangle hiders at this size).
    let text =
        std::fs::read_to_string(root().join("tests/data/fuzz/render-huge-unflat-pieces.toml"));
    let text = text.unwrap().replace("samples = 16", "samples = 4");
    check(
        &case(&text, &[]),
        Expect::Renders,
        &["--width", "320", "--height", "240"],
    );
    let teapot = teapot_file();
    for xf in [
        "{ scale = [1e30, 1e30, 1e30] }",
        "{ translate = [0.0, -1.0, 0.0] }, { scale = [1e12, 1e12, 1e12] }",
    ] {
        let c = case(&scene("", CAM, &teapot_object(xf)), &[("teapot", &teapot)]);
        check(&c, Expect::Renders, &[]);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class1_tiny_flatness_is_clamped_with_a_warning() {
    let teapot = teapot_file();
    for f in ["1e-6", "1e-30", "0.001"] {
        let c = case(
            &scene(
                &format!("flatness = {f}"),
                CAM,
                &teapot_object("{ rotate = [-90.0, 1.0, 0.0, 0.0] }"),
            ),
            &[("teapot", &teapot)],
        );
        let err = check(&c, Expect::Renders, &[]);
        // The triangle hiders subdivide by flatness; Reyes dices by shading rate.
        assert!(err[0].contains("warning: flatness"), "{err:?}");
        assert!(err[1].contains("warning: flatness"), "{err:?}");
    }
}

// ---- 2. Unbounded memory in the Reyes hider --------------------------------

fn patchmesh(far: usize, p: [f64; 3]) -> String {
    let mut pts = Vec::new();
    for v in 0..7 {
        for u in 0..4 {
            pts.push([u as f64 - 1.5, v as f64 * 0.5 - 1.5, 0.2 * (u % 2) as f64]);
        }
    }
    pts[far] = p;
    format!(
        "[[object]]\ntype = \"patchmesh\"\nnu = 4\nnv = 7\nbasis = \"b-spline\"\npoints = {}\n",
        points(&pts)
    )
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class2_reyes_patch_mesh_with_a_control_point_near_1e19() {
    for (k, p) in [
        (9, [1e19, 1e19, -1e19]),
        (13, [0.0, 0.0, 1e19]),
        (14, [3e18, -1e19, 5.0]),
        (0, [0.1, 0.2, -9e18]),
    ] {
        let c = case(&scene("shading_rate = 0.25", CAM, &patchmesh(k, p)), &[]);
        check(&c, Expect::Renders, &[]);
    }
    // A mesh triangle with a vertex there.
    let tri = "[[object]]\ntype = \"polygon\"\nvertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1e19, 1e19, -1e19]]\n";
    check(&case(&scene("", CAM, tri), &[]), Expect::Renders, &[]);
}

// ---- 3. Numbers finite as f64 but not as f32; degenerate cameras ------------

#[test]
fn class3_numbers_beyond_f32_are_errors_at_their_line() {
    let sq = "[[object]]\ntype = \"polygon\"\nvertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]\n";
    let base = scene("", CAM, sq);
    let line = |s: &str, needle: &str| s.lines().position(|l| l.contains(needle)).unwrap() + 1;
    for (from, to, msg) in [
        (
            "samples = 4",
            "samples = 4\nbackground = [1e39, 0.0, 0.0]",
            "single precision",
        ),
        (
            "type = \"distant\"",
            "type = \"distant\"\nintensity = 1e39",
            // A shade-tree parameter since the shading rewrite, checked there.
            "finite",
        ),
        (
            "eye = [0.0, 0.0, 5.0]",
            "eye = [0.0, 1e39, 5.0]",
            "single precision",
        ),
        (
            "[-1.0, -1.0, 0.0], [1.0",
            "[-1.0, -3.5e38, 0.0], [1.0",
            "single precision",
        ),
        (
            "look_at = [0.0, 0.0, 0.0]",
            "look_at = [0.0, 0.0, 0.0]\nfov_y = 1e-45",
            "fov_y",
        ),
        (
            "look_at = [0.0, 0.0, 0.0]",
            "look_at = [0.0, 0.0, 0.0]\nfov_y = 1e-4",
            "fov_y",
        ),
        (
            "look_at = [0.0, 0.0, 0.0]",
            "look_at = [0.0, 0.0, 0.0]\nnear = 1e-45",
            "near",
        ),
        // Different as f64, the same as f32.
        (
            "look_at = [0.0, 0.0, 0.0]",
            "look_at = [0.0, 0.0, 5.0000000001]",
            "coincide",
        ),
        // Finite, but the view direction or transform overflows.
        (
            "eye = [0.0, 0.0, 5.0]",
            "eye = [3e38, 3e38, 3e38]",
            "overflows",
        ),
        (
            "eye = [0.0, 0.0, 5.0]",
            "eye = [1e30, 0.0, 5.0]",
            "overflows",
        ),
    ] {
        let s = base.replace(from, to);
        let target = to.lines().last().unwrap();
        let at = line(&s, target);
        let c = case(&s, &[]);
        check(&c, Expect::Fails("scene.toml", at, msg), &[]);
    }
    // Transforms and positions that overflow once applied.
    for (xf, msg) in [
        ("{ scale = [1e30, 1e30, 1e30] }, { scale = [1e30, 1.0, 1.0] }", "overflows"),
        ("{ scale = [1e-20, 1.0, 1.0] }, { scale = [1e-20, 1.0, 1.0] }", "singular"),
        ("{ matrix = [1e38, 0, 0, 0, 0, 1e38, 0, 0, 0, 0, 1e38, 0, 0, 0, 0, 1] }, { scale = [10.0, 10.0, 10.0] }", "overflows"),
    ] {
        let obj = format!("{sq}transform = [{xf}]\n");
        let s = scene("", CAM, &obj);
        let c = case(&s, &[]);
        check(&c, Expect::Fails("scene.toml", line(&s, "transform = "), msg), &[]);
    }
    let obj = format!(
        "{}transform = [{{ scale = [10.0, 10.0, 10.0] }}]\n",
        sq.replace("[0.0, 1.0, 0.0]", "[0.0, 3e38, 0.0]")
    );
    let s = scene("", CAM, &obj);
    check(
        &case(&s, &[]),
        Expect::Fails("scene.toml", line(&s, "type = \"polygon\""), "overflow"),
        &[],
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class3_extreme_but_legal_values_give_finite_pixels() {
    let sq = "[[material]]\nname = \"hot\"\nshader = \"plastic\"\ncolor = [3e38, 3e38, 3e38]\nspecular_color = [3e38, 0.0, 0.0]\n\n[[object]]\ntype = \"polygon\"\nmaterial = \"hot\"\nvertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]\n";
    let s = scene("", CAM, sq)
        .replace(
            "samples = 4",
            "samples = 4\nbackground = [3.4e38, 3.4e38, 0.0]",
        )
        .replace("type = \"distant\"", "type = \"distant\"\nintensity = 3e38");
    check(
        &case(&s, &[]),
        Expect::Renders,
        &["--filter", "catmull-rom"],
    );
    // A huge, finite eye position (far from everything; beyond ~1.8e19 the view
    // direction cannot be normalised in f32, which is an error).
    let cam = "eye = [1e18, 1e18, 1e18]\nlook_at = [0.0, 0.0, 0.0]\nfar = 1e38";
    check(&case(&scene("", cam, sq), &[]), Expect::Renders, &[]);
}

// ---- 4. MTL and OBJ errors at their own lines; non-UTF-8 input ---------------

const TRI_OBJ: &str = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n";

fn mesh_scene() -> String {
    scene(
        "",
        "eye = [0.3, 0.3, 3.0]\nlook_at = [0.3, 0.3, 0.0]",
        "[[object]]\ntype = \"mesh\"\nfile = \"m.obj\"\n",
    )
}

#[test]
fn class4_malformed_mtl_is_an_error_at_the_mtl_line() {
    let s = mesh_scene();
    for (mtl, line, msg) in [
        ("newmtl red\nKd 1 0\n", 2, "Kd needs one or three numbers"),
        ("newmtl red\n\n\nKs 0.5 x 0.5\n", 4, "\"x\""),
        ("# lib\nnewmtl red\nNs\n", 3, "Ns needs one number"),
        ("newmtl red\nNs 1e39\n", 2, "finite"),
        ("Kd 1 1 1\nnewmtl red\n", 1, "before any newmtl"),
        ("newmtl red\nillum 2.5\n", 2, "illum"),
    ] {
        let c = case(
            &s,
            &[("m.obj", TRI_OBJ.as_bytes()), ("m.mtl", mtl.as_bytes())],
        );
        check(&c, Expect::Fails("m.mtl", line, msg), &[]);
    }
    // `Kd 1` (a grey, as the MTL spec allows) made tobj panic; now it renders.
    let c = case(
        &s,
        &[
            ("m.obj", TRI_OBJ.as_bytes()),
            ("m.mtl", b"newmtl red\nKd 1\n"),
        ],
    );
    check(&c, Expect::Renders, &[]);
    // A non-UTF-8 MTL, at its line.
    let c = case(
        &s,
        &[
            ("m.obj", TRI_OBJ.as_bytes()),
            ("m.mtl", b"newmtl red\nKd 1 1 1\n# \xff\xfe\n"),
        ],
    );
    check(&c, Expect::Fails("m.mtl", 3, "UTF-8"), &[]);
}

#[test]
fn class4_obj_errors_at_their_own_lines() {
    let s = mesh_scene();
    for (obj, line, msg) in [
        ("v 0 0 0\nv 1 0 0\nv 0 1e39 0\nf 1 2 3\n", 3, "non-finite"),
        (
            "v 0 0 0\nv 1 0 0\n\nv 0 1 0\nvn 0 0 1e40\nf 1 2 3\nv -3.5e38 0 0\nf 1 2 4\n",
            7,
            "non-finite",
        ),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", 4, "malformed OBJ"),
        ("v 0 0 0\nv 1 0 x\nv 0 1 0\nf 1 2 3\n", 2, "malformed OBJ"),
    ] {
        let c = case(&s, &[("m.obj", obj.as_bytes())]);
        check(&c, Expect::Fails("m.obj", line, msg), &[]);
    }
    // Indices tobj would turn into overflowing offsets (found by fuzzing).
    for (obj, line, msg) in [
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/-3 2/1 3/1\n",
            5,
            "texture coordinate index -3",
        ),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", 4, "vertex index 0"),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n\nf 1//1 2//-2 3//1\n",
            6,
            "normal index -2",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999\n",
            4,
            "vertex index 99999999999999",
        ),
    ] {
        let c = case(&s, &[("m.obj", obj.as_bytes())]);
        check(&c, Expect::Fails("m.obj", line, msg), &[]);
    }
    let latin1 = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n# caf\xe9\nf 1 2 3\n";
    let c = case(&s, &[("m.obj", latin1)]);
    check(&c, Expect::Fails("m.obj", 4, "UTF-8"), &[]);
}

#[test]
fn class4_non_utf8_scene_is_reported_at_its_line() {
    let s = scene("", CAM, "");
    let mut bytes = s.into_bytes();
    // A Latin-1 comment on line 3.
    let nl = bytes
        .iter()
        .enumerate()
        .filter(|(_, &b)| b == b'\n')
        .nth(1)
        .unwrap()
        .0;
    bytes.splice(nl + 1..nl + 1, b"# \xe9t\xe9\n".iter().copied());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("scene.toml");
    std::fs::write(&p, &bytes).unwrap();
    let c = Case { dir, scene: p };
    check(&c, Expect::Fails("scene.toml", 3, "UTF-8"), &[]);
}

// ---- 5. Counts that ask for huge allocations; files that are not files -------

#[test]
fn class5_counts_are_not_trusted() {
    let s = scene("", CAM, "[[object]]\ntype = \"patches\"\nfile = \"p\"\n");
    let idx = (1..=16)
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(",");
    for (text, line, msg) in [
        // 2 lines asking for 16 777 215 patches (2.28 GB reserved before the fix).
        (format!("16777215\n{idx}\n"), 2, "unexpected end of file"),
        (
            format!("1\n{idx}\n16777215\n0,0,0\n"),
            4,
            "unexpected end of file",
        ),
        ("16777216\n".to_string(), 1, "patch count"),
        (
            format!("1\n{idx}\n99999999999999999999\n"),
            3,
            "vertex count",
        ),
    ] {
        let c = case(&s, &[("p", text.as_bytes())]);
        check(&c, Expect::Fails("p", line, msg), &[]);
    }
}

#[test]
fn class5_devices_fifos_and_directories_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    let cpath = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid C string and mode.
    assert_eq!(unsafe { libc::mkfifo(cpath.as_ptr(), 0o600) }, 0);
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    for kind in ["patches", "mesh"] {
        for (file, msg) in [
            ("/dev/zero", "not a regular file"),
            (fifo.to_str().unwrap(), "not a regular file"),
            (sub.to_str().unwrap(), "directory"),
        ] {
            let obj = format!("[[object]]\ntype = \"{kind}\"\nfile = \"{file}\"\n");
            let s = scene("", CAM, &obj);
            let at = s.lines().position(|l| l.starts_with("file =")).unwrap() + 1;
            check(&case(&s, &[]), Expect::Fails("scene.toml", at, msg), &[]);
        }
    }
    // An MTL that is a device.
    let obj = "mtllib /dev/zero\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let c = case(&mesh_scene(), &[("m.obj", obj.as_bytes())]);
    let o = run_limited(
        &[
            "render",
            c.scene.to_str().unwrap(),
            "-o",
            c.dir.path().join("o.png").to_str().unwrap(),
        ],
        None,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a regular file"), "{err}");
    // The scene file itself.
    for bad in ["/dev/zero", fifo.to_str().unwrap()] {
        let o = run_limited(
            &[
                "render",
                bad,
                "-o",
                dir.path().join("o.png").to_str().unwrap(),
            ],
            None,
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("not a regular file"), "{err}");
    }
}

// ---- 6. Write errors ------------------------------------------------------------

#[test]
fn class6_write_errors_exit_1_and_leave_no_file() {
    let s = square_scene("")
        .replace("width = 32", "width = 256")
        .replace("height = 24", "height = 192");
    let c = case(&s, &[]);
    for (name, extra) in [
        ("o.png", &[][..]),
        ("o.png", &["--bit-depth", "16", "--alpha"][..]),
        ("o.exr", &[][..]),
        ("o.exr", &["--exr-compression", "none", "--exr-half"][..]),
    ] {
        let out = c.dir.path().join(name);
        let mut args = vec![
            "render",
            c.scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ];
        args.extend_from_slice(extra);
        // The file's size without a limit, then limits that fail the first write,
        // one in the middle, and the very last bytes (the final flush).
        let o = run_limited(&args, None);
        assert_eq!(o.status.code(), Some(0));
        let size = std::fs::metadata(&out).unwrap().len();
        std::fs::remove_file(&out).unwrap();
        for limit in [16, size / 2, size - 1] {
            for threads in ["1", "2"] {
                let mut a = args.clone();
                a.extend_from_slice(&["--threads", threads]);
                let o = run_limited(&a, Some(limit));
                let err = String::from_utf8_lossy(&o.stderr);
                let what = format!("{name} {extra:?}, {limit} of {size} bytes, {threads} threads");
                assert_eq!(o.status.code(), Some(1), "{what}: {err}");
                assert!(
                    err.contains(name),
                    "{what}: the message names the output: {err}"
                );
                assert!(!err.contains("panicked"), "{what}: {err}");
                assert_eq!(files_in(c.dir.path()), ["scene.toml"], "{what}: {err}");
            }
        }
    }
}

// ---- 7. The floor passing under the eye (Reyes against the reference) ------------

fn floor_scene(eye_height: f32, near: f32) -> scanrender::Scene {
    let text = format!(
        r#"[image]
width = 160
height = 120
samples = 16
background = [0.2, 0.3, 0.6]
[camera]
eye = [0.0, {eye_height}, 0.0]
look_at = [0.0, {eye_height}, -10.0]
near = {near}
far = 10000.0
[[light]]
type = "ambient"
[[light]]
type = "distant"
direction = [0.3, -1.0, -0.2]
[[material]]
name = "floor"
shader = "matte"
color = [0.9, 0.8, 0.6]
[[object]]
type = "polygon"
material = "floor"
vertices = [[-500.0, 0.0, 500.0], [500.0, 0.0, 500.0], [500.0, 0.0, -500.0], [-500.0, 0.0, -500.0]]
"#
    );
    scanrender::Scene::from_toml_str(Path::new("floor.toml"), &text).unwrap()
}

fn render_with(
    scene: &scanrender::Scene,
    hider: scanrender::scene::HiderKind,
) -> (Vec<[f32; 4]>, scanrender::Stats) {
    let mut s = scene.clone();
    s.render.hider = hider;
    let mut sink = scanrender::sink::MemorySink::default();
    let stats = scanrender::render(&s, &scanrender::RenderOptions::default(), &mut sink).unwrap();
    (sink.rgba, stats)
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class7_reyes_keeps_the_floor_under_the_eye() {
    use scanrender::scene::HiderKind;
    // 0.01 under the eye: eye-split until culled; 0.001 (with a near plane close
    // enough for the floor to show from 0.0024 away): some pieces still span the
    // eye plane at the limit and are diced with their eye-crossing micropolygons
    // culled.
    for (h, near, diced) in [(0.01, 0.001, false), (0.001, 1e-5, true)] {
        let scene = floor_scene(h, near);
        let (reference, _) = render_with(&scene, HiderKind::Reference);
        let (reyes, stats) = render_with(&scene, HiderKind::Reyes);
        let db = psnr_srgb(&reyes, &reference);
        assert!(
            db >= 30.0,
            "eye {h} above the floor: Reyes vs reference {db:.1} dB"
        );
        assert_eq!(stats.reyes_eye_diced > 0, diced, "{stats}");
        if !diced {
            assert_eq!(stats.reyes_capped, 0, "{stats}");
        }
        // The floor covers the lower half of the image.
        let covered = reyes.iter().filter(|p| p[3] > 0.99).count();
        assert!(
            covered >= reyes.len() * 45 / 100,
            "{covered} of {}",
            reyes.len()
        );
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class7_floor_scenes_render_in_every_hider_under_the_limits() {
    for h in ["0.01", "1e-6", "0.0"] {
        let body = "[[object]]\ntype = \"polygon\"\nvertices = [[-500.0, 0.0, 500.0], [500.0, 0.0, 500.0], [500.0, 0.0, -500.0], [-500.0, 0.0, -500.0]]\n";
        let cam = format!(
            "eye = [0.0, {h}, 0.0]\nlook_at = [0.0, {h}, -10.0]\nnear = 0.001\nfar = 10000.0"
        );
        check(&case(&scene("", &cam, body), &[]), Expect::Renders, &[]);
    }
}

// ---- 8. Signals remove the .partial ----------------------------------------------

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn class8_signals_remove_the_partial_file() {
    let s = square_scene("")
        .replace("width = 32", "width = 8192")
        .replace("height = 24", "height = 8192")
        .replace("samples = 4", "samples = 64");
    let c = case(&s, &[]);
    for (sig, name) in [
        (libc::SIGTERM, "o.png"),
        (libc::SIGINT, "o.exr"),
        (libc::SIGHUP, "o.png"),
        (libc::SIGABRT, "o.png"),
    ] {
        let out = c.dir.path().join(name);
        let partial = c.dir.path().join(format!("{name}.partial"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_scanrender"));
        cmd.args([
            "render",
            c.scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stderr(Stdio::null());
        // No core file from SIGABRT.
        // SAFETY: setrlimit only, between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                let l = libc::rlimit {
                    rlim_cur: 0,
                    rlim_max: 0,
                };
                libc::setrlimit(libc::RLIMIT_CORE, &l);
                Ok(())
            });
        }
        let mut child = cmd.spawn().unwrap();
        let start = Instant::now();
        while !partial.exists() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "no partial file appeared"
            );
            assert!(
                child.try_wait().unwrap().is_none(),
                "the render ended before the signal"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
        let status = child.wait().unwrap();
        assert!(!status.success(), "signal {sig}");
        assert_eq!(files_in(c.dir.path()), ["scene.toml"], "signal {sig}");
    }
}

// ---- The memory estimate ----------------------------------------------------------

#[test]
fn memory_estimate_is_shown_and_max_memory_refuses_a_render_over_it() {
    let c = case(&square_scene(""), &[]);
    let out = c.dir.path().join("o.png");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "render",
            c.scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        run_limited(&a, None)
    };
    let o = run(&["--stats"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let bytes: u64 = err
        .lines()
        .find(|l| l.starts_with("memory estimate"))
        .and_then(|l| l.split_whitespace().nth(2))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no estimate in {err}"));
    assert!(bytes > 1 << 20, "{bytes}");
    std::fs::remove_file(&out).unwrap();
    // Just under the estimate: refused before anything is written.
    let o = run(&["--max-memory", &(bytes - 1).to_string()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--max-memory"), "{err}");
    assert_eq!(files_in(c.dir.path()), ["scene.toml"]);
    // At the estimate, and with a suffix, it renders.
    for limit in [bytes.to_string(), "1G".to_string()] {
        let o = run(&["--max-memory", &limit]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let o = run(&["--max-memory", "lots"]);
    assert_eq!(o.status.code(), Some(2));
}

/// Found by the `render` fuzz target: a vertex projecting beyond i64's range made
/// the tile binning's integer arithmetic overflow (a panic with overflow checks, a
/// wrapped range — the triangle silently missing — without); and past ~1e17 px
/// the edge functions had no precision left on screen (the triangle vanished), so
/// triangles are now clipped to a guard band. A triangle reaching 1e22 away must
/// cover what the same triangle reaching 1e4 away covers.
#[test]
fn a_vertex_projecting_beyond_i64_is_still_drawn() {
    // The fuzzer's own input (a patch mesh with a point at 1.2e22) renders.
    let text = std::fs::read_to_string(root().join("tests/data/fuzz/render-bin-overflow.toml"));
    let c = case(
        &text
            .unwrap()
            .replace("height = 479", "height = 47")
            .replace("width = 640", "width = 64"),
        &[],
    );
    check(&c, Expect::Renders, &[]);
    use scanrender::scene::HiderKind;
    let tri = |far: &str| {
        let text = format!(
            "[image]\nwidth = 48\nheight = 32\n[camera]\n{CAM}\n[[material]]\nname = \"w\"\n\
             shader = \"constant\"\n[[object]]\ntype = \"polygon\"\nmaterial = \"w\"\n\
             vertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [{far}, {far}, 0.0]]\n"
        );
        scanrender::Scene::from_toml_str(Path::new("t.toml"), &text).unwrap()
    };
    for hider in [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes] {
        let (near, _) = render_with(&tri("1e4"), hider);
        let (far, _) = render_with(&tri("1.2e22"), hider);
        let covered = near.iter().filter(|p| p[3] > 0.5).count();
        assert!(covered > 200, "{hider:?}: {covered}");
        let db = psnr_srgb(&far, &near);
        assert!(db >= 40.0, "{hider:?}: {db:.1} dB");
    }
}
