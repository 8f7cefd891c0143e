//! `--resume` (issue 17): a render killed with SIGKILL at a random strip and resumed
//! writes the bytes of an uninterrupted render, PNG and EXR; a resume with other
//! settings, or from a truncated or corrupt resume state, is refused (exit 2) with
//! nothing written under the output name.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

const HEADER: u64 = 56;
const RECORD: u64 = 20;

/// Size and sampling that make the bunny take a while on one thread, in strips
/// of 4 rows (128 of them).
const ARGS: &[&str] = &[
    "--width",
    "384",
    "--height",
    "512",
    "--samples",
    "9",
    "--strip-height",
    "4",
    "--threads",
    "1",
    "--quiet",
];

fn path_with(p: &Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Starts a resumable render of the bunny into `out` and SIGKILLs it once its
/// journal records `strips` strips; returns whether it was killed (not finished).
fn kill_after(out: &Path, strips: u64, extra: &[&str]) -> bool {
    let scene = root().join("scenes/bunny.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_scanrender"))
        .args([
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(ARGS)
        .args(extra)
        .arg("--resume")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let journal = path_with(out, ".resume");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        let len = std::fs::metadata(&journal).map_or(0, |m| m.len());
        if len >= HEADER + strips * RECORD || start.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_micros(300));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    true
}

/// A strip count in 1..=96 that differs from run to run (printed, to reproduce).
fn random_strip() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    1 + u64::from(nanos) % 96
}

/// `extra`: more options, for all three renders.
fn killed_and_resumed_equals_uninterrupted(ext: &str, extra: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("scenes/bunny.toml");
    let reference = dir.path().join(format!("ref.{ext}"));
    let mut args = ARGS.to_vec();
    args.extend_from_slice(extra);
    let o = render_cli(&scene, &reference, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let out = dir.path().join(format!("out.{ext}"));
    let k = random_strip();
    eprintln!("{ext}: killing after strip {k}");
    // The journal records only strips that end on a block boundary (every 8th
    // for PIZ's 32-line blocks): the count it is polled for is of records.
    let k = if extra.contains(&"piz") { 1 + k / 8 } else { k };
    assert!(
        kill_after(&out, k, extra),
        "the render finished before record {k} was killed"
    );
    assert!(!out.exists(), "a killed render left its output");
    assert!(path_with(&out, ".resume").exists());

    args.extend(["--resume", "--stats"]);
    let o = render_cli(&scene, &out, &args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // It did resume: fewer than all 128 strips were rendered.
    let strips: u64 = err
        .lines()
        .find_map(|l| l.trim().strip_prefix("strips"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap();
    assert!(
        strips <= 128 - k,
        "rendered {strips} strips after {k} were done"
    );
    assert!(
        std::fs::read(&out).unwrap() == std::fs::read(&reference).unwrap(),
        "{ext}: the resumed file differs from an uninterrupted render"
    );
    assert_eq!(
        files_in(dir.path()),
        [format!("out.{ext}"), format!("ref.{ext}")],
        "the resume state is gone"
    );
}

#[test]
fn killed_png_render_resumes_to_the_same_bytes() {
    killed_and_resumed_equals_uninterrupted("png", &[]);
}

#[test]
fn killed_exr_render_resumes_to_the_same_bytes() {
    killed_and_resumed_equals_uninterrupted("exr", &[]);
}

/// PIZ blocks are 32 rows, 8 strips of 4: blocks straddle strips, and the render
/// resumes at the last strip that ended on a block boundary.
#[test]
fn killed_exr_render_with_blocks_across_strips_resumes_to_the_same_bytes() {
    killed_and_resumed_equals_uninterrupted("exr", &["--exr-compression", "piz"]);
}

/// The resume state of a small render that stopped at its very end: the output
/// name is a directory, so the final rename fails and the journal and data stay
/// (as a kill at that point leaves them).
fn interrupted(dir: &Path, ext: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let scene = write(dir, "scene.toml", &square_scene(""));
    let out = dir.join(format!("out.{ext}"));
    std::fs::create_dir(&out).unwrap();
    let mut args = vec!["--quiet", "--strip-height", "4", "--resume"];
    args.extend_from_slice(extra);
    let o = render_cli(&scene, &out, &args);
    assert_ne!(o.status.code(), Some(0));
    std::fs::remove_dir(&out).unwrap();
    (scene, out)
}

#[test]
fn resume_with_other_settings_is_refused() {
    for ext in ["png", "exr"] {
        let dir = tempfile::tempdir().unwrap();
        let (scene, out) = interrupted(dir.path(), ext, &[]);
        for other in [
            &["--seed", "3"][..],
            &["--samples", "9"],
            &["--width", "30"],
            &["--strip-height", "8"],
        ] {
            let mut args = vec!["--quiet", "--resume"];
            if other[0] != "--strip-height" {
                args.extend(["--strip-height", "4"]);
            }
            args.extend_from_slice(other);
            let o = render_cli(&scene, &out, &args);
            assert_refused(dir.path(), &out, &o, "different scene or settings");
        }
        // The output encoding counts too.
        let other: &[&str] = if ext == "png" {
            &["--bit-depth", "16"]
        } else {
            &["--exr-compression", "zips"]
        };
        let mut args = vec!["--quiet", "--strip-height", "4", "--resume"];
        args.extend_from_slice(other);
        let o = render_cli(&scene, &out, &args);
        assert_refused(dir.path(), &out, &o, "different scene or settings");
        // So does a referenced scene file's content: the scene edited.
        std::fs::write(&scene, square_scene("").replace("0.25]", "0.5]")).unwrap();
        let o = render_cli(
            &scene,
            &out,
            &["--quiet", "--strip-height", "4", "--resume"],
        );
        assert_refused(dir.path(), &out, &o, "different scene or settings");
        // The same settings resume.
        std::fs::write(&scene, square_scene("")).unwrap();
        let o = render_cli(
            &scene,
            &out,
            &["--quiet", "--strip-height", "4", "--resume"],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn truncated_or_corrupt_resume_state_is_refused() {
    for ext in ["png", "exr"] {
        let dir = tempfile::tempdir().unwrap();
        let (scene, out) = interrupted(dir.path(), ext, &[]);
        let journal = path_with(&out, ".resume");
        let data = if ext == "png" {
            path_with(&out, ".rows")
        } else {
            path_with(&out, ".partial")
        };
        let (j, d) = (
            std::fs::read(&journal).unwrap(),
            std::fs::read(&data).unwrap(),
        );
        let run = || {
            render_cli(
                &scene,
                &out,
                &["--quiet", "--strip-height", "4", "--resume"],
            )
        };
        let cases: Vec<(Vec<u8>, Vec<u8>, &str)> = vec![
            // The journal cut inside its header, and inside a record.
            (j[..40].to_vec(), d.clone(), "truncated"),
            (j[..j.len() - 7].to_vec(), d.clone(), "truncated"),
            // A flipped byte in the journal, and in the data.
            (
                {
                    let mut b = j.clone();
                    b[60] ^= 0x40;
                    b
                },
                d.clone(),
                "corrupt",
            ),
            (
                j.clone(),
                {
                    let mut b = d.clone();
                    let at = b.len() - 5;
                    b[at] ^= 0x40;
                    b
                },
                "corrupt",
            ),
            // The data cut short of what the journal records.
            (j.clone(), d[..d.len() / 2].to_vec(), "truncated"),
            // Not a resume file at all.
            (
                b"hello, world: this is not a journal at all, but long enough to be read as one"
                    .to_vec(),
                d.clone(),
                "not a scanrender resume file",
            ),
        ];
        for (jb, db, says) in cases {
            std::fs::write(&journal, &jb).unwrap();
            std::fs::write(&data, &db).unwrap();
            let o = run();
            assert_refused(dir.path(), &out, &o, says);
            // The state is left as it was, for the user to look at.
            assert_eq!(std::fs::read(&journal).unwrap(), jb);
        }
    }
}
