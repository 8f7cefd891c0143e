//! One render as a child process: its whole-process wall time and peak memory.
//!
//! Renders run as `scanrender render …` children rather than in the bench's own
//! process so that each one's peak resident set is its own and its time includes
//! everything a user waits for: loading, the render and the file written. The peak
//! is the child's own `VmHWM`, which it prints with `--stats` (always passed):
//! `wait4`'s `ru_maxrss` (what `/usr/bin/time %M` prints) starts from the parent's
//! high-water mark at exec on Linux, so it is only the fallback.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use crate::error::{Error, Result};

/// What one child run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Measured {
    /// Wall time from spawn to exit, seconds.
    pub seconds: f64,
    /// Peak resident set size of the child, bytes (0 where the platform does not
    /// report it).
    pub peak_rss: u64,
    /// What the child printed on stderr (its `--stats`, warnings).
    pub stderr: String,
}

/// How to start renders: the `scanrender` executable.
#[derive(Clone, Debug)]
pub struct Runner {
    pub exe: PathBuf,
    /// Folder for the children's stderr logs.
    pub scratch: PathBuf,
}

impl Runner {
    /// Runs `scanrender render SCENE -o OUT ARGS…` and measures it. A child that
    /// fails is an error carrying its stderr.
    pub fn render(&self, scene: &Path, out: &Path, args: &[String]) -> Result<Measured> {
        let log = self.scratch.join("child-stderr.txt");
        let err = std::fs::File::create(&log).map_err(|e| Error::io(&log, e))?;
        let mut cmd = Command::new(&self.exe);
        cmd.arg("render")
            .arg(scene)
            .arg("-o")
            .arg(out)
            .arg("--quiet")
            .args(args)
            .args((!args.iter().any(|a| a == "--stats")).then_some("--stats"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(err));
        let t0 = Instant::now();
        let child = cmd.spawn().map_err(|e| Error::io(&self.exe, e))?;
        let (ok, peak_rss) = wait(child)?;
        let seconds = t0.elapsed().as_secs_f64();
        let stderr = std::fs::read_to_string(&log).unwrap_or_default();
        if !ok {
            return Err(Error::Render(format!(
                "bench render of {} {} failed: {}",
                scene.display(),
                args.join(" "),
                stderr.trim()
            )));
        }
        // The child's own VmHWM from its --stats: wait4's ru_maxrss starts from the
        // parent's high-water mark at exec (Linux carries it over), so every child
        // of a bench holding images looked at least as big as the bench.
        let peak_rss = super::scaling::stat(&stderr, "peak resident bytes").unwrap_or(peak_rss);
        Ok(Measured {
            seconds,
            peak_rss,
            stderr,
        })
    }
}

/// Waits for `child`; returns whether it exited with 0, and its peak RSS in bytes.
#[cfg(target_os = "linux")]
fn wait(child: std::process::Child) -> Result<(bool, u64)> {
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to overwrite.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: `pid` is our own child, not yet reaped (std never waits on it:
        // the Child is dropped without `wait`), and both out-pointers are valid.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if r == pid {
            break;
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(Error::Render(format!("wait4 on a bench render: {e}")));
        }
    }
    drop(child);
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    // Linux reports ru_maxrss in KiB.
    Ok((ok, usage.ru_maxrss.max(0) as u64 * 1024))
}

#[cfg(not(target_os = "linux"))]
fn wait(mut child: std::process::Child) -> Result<(bool, u64)> {
    let s = child
        .wait()
        .map_err(|e| Error::Render(format!("waiting for a bench render: {e}")))?;
    Ok((s.success(), 0))
}
