//! Output file discipline: a render writes `NAME.partial` beside the final name and
//! renames it only when every byte is known to be on disk, so a failed, killed or
//! interrupted render never leaves a file under the output name.
//!
//! * Every write goes through an [`OutputFile`], which records the first error it
//!   sees — including the one a `BufWriter` hits when it flushes on drop, which it
//!   would otherwise throw away (that lost a PNG write error: a full disk gave exit
//!   0 and a truncated PNG). [`PartialFile::commit`] fails on a recorded error,
//!   then syncs the file (`fsync`) and only then renames it.
//! * Dropping a [`PartialFile`] without committing removes the partial file (an
//!   error, a panic unwinding).
//! * A signal that ends the process (SIGINT, SIGTERM, SIGHUP, SIGQUIT, and SIGABRT,
//!   which an allocation failure raises) runs no destructors, so partial files are
//!   also kept in a **registry of temporary paths** that a signal handler unlinks
//!   before the default action ends the process ([`install_signal_cleanup`], called
//!   by the CLI; a library never installs handlers itself). A render that wants its
//!   partial output to survive a kill — a resumable render, which continues from
//!   the strips already on disk — opens it with [`PartialFile::open_resumable`],
//!   which is not registered and not removed on drop.
//! * **Writeback while rendering**: the page cache holds what a render writes until
//!   the commit's `fsync`, which for a large EXR (376 MB at 8192²) then waits
//!   ~0.2 s for the disk with every core idle. A sink reports how far it has
//!   written ([`PartialFile::written`]); every [`WRITEBACK_STEP`] bytes a
//!   background thread syncs the data written so far (`fdatasync` on a second
//!   handle), so the disk works while the render does and the commit's sync only
//!   has the tail to wait for. It changes when bytes reach the disk, never which.

use std::ffi::CString;
use std::fs;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicPtr, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use crate::error::{Error, Result};

/// The first write error an [`OutputFile`] met: (kind, message), as io::Error is
/// not Clone.
type FirstError = Arc<Mutex<Option<(io::ErrorKind, String)>>>;

/// A partial output file and the final name it becomes.
pub struct PartialFile {
    final_path: PathBuf,
    temp_path: PathBuf,
    /// A second handle on the file, to sync it before the rename.
    file: fs::File,
    error: FirstError,
    /// Its slot in the signal-cleanup registry, if registered.
    slot: Option<usize>,
    committed: bool,
    /// A resumable render's partial file outlives a failure: it is the state the
    /// next `--resume` run continues from.
    keep: bool,
    writeback: Writeback,
}

/// Bytes written between two background syncs: large enough that a sync has
/// real work and few threads wake, small enough that the commit's final sync
/// waits for little (at the ~1–2 GB/s this VM's disk takes, 64 MiB is ~50 ms).
pub const WRITEBACK_STEP: u64 = 64 << 20;

/// The background syncing of a [`PartialFile`]: a thread that runs `sync_data`
/// on its own handle whenever asked, started on the first request.
#[derive(Default)]
struct Writeback {
    /// The offset up to which a sync was last requested.
    requested: u64,
    worker: Option<(mpsc::Sender<()>, JoinHandle<io::Result<()>>)>,
}

impl Writeback {
    /// Asks for a sync of what is written, once `end` is a step past the last
    /// request. A failure to start the thread only loses the overlap: the
    /// commit syncs everything anyway.
    fn request(&mut self, file: &fs::File, end: u64, step: u64) {
        if end < self.requested + step {
            return;
        }
        self.requested = end;
        if self.worker.is_none() {
            let Ok(f) = file.try_clone() else { return };
            let (tx, rx) = mpsc::channel::<()>();
            let spawned = std::thread::Builder::new()
                .name("writeback".into())
                .spawn(move || {
                    while rx.recv().is_ok() {
                        // Requests that queued during a sync are covered by the next.
                        while rx.try_recv().is_ok() {}
                        f.sync_data()?;
                    }
                    Ok(())
                });
            match spawned {
                Ok(h) => self.worker = Some((tx, h)),
                Err(_) => return,
            }
        }
        if let Some((tx, _)) = &self.worker {
            // A send fails only if the thread ended on an error, which `finish` reports.
            let _ = tx.send(());
        }
    }

    /// Stops the thread after its last sync and returns the first error it met.
    fn finish(&mut self) -> io::Result<()> {
        match self.worker.take() {
            None => Ok(()),
            Some((tx, h)) => {
                drop(tx);
                h.join()
                    .unwrap_or_else(|_| Err(io::Error::other("writeback thread panicked")))
            }
        }
    }
}

/// The writing end of a [`PartialFile`]: a file that remembers its first error.
pub struct OutputFile {
    file: fs::File,
    error: FirstError,
}

impl OutputFile {
    fn note<T>(&self, r: io::Result<T>) -> io::Result<T> {
        if let Err(e) = &r {
            let mut first = self.error.lock().unwrap_or_else(|p| p.into_inner());
            first.get_or_insert_with(|| (e.kind(), e.to_string()));
        }
        r
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = self.file.write(buf);
        self.note(r)
    }

    fn flush(&mut self) -> io::Result<()> {
        let r = self.file.flush();
        self.note(r)
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let r = self.file.seek(pos);
        self.note(r)
    }
}

/// `NAME.partial` for `NAME`: where a render writes before the rename.
pub fn partial_path(final_path: &Path) -> PathBuf {
    let mut name = final_path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

impl PartialFile {
    /// The partial file `temp_path`, open as `file`, in registry `slot` (if
    /// registered); `keep`: left on disk when dropped uncommitted.
    fn new(
        final_path: &Path,
        temp_path: PathBuf,
        file: &fs::File,
        slot: Option<usize>,
        keep: bool,
    ) -> Result<Self> {
        let second = file.try_clone().map_err(|e| {
            if let Some(s) = slot {
                unregister(s);
            }
            if !keep {
                let _ = fs::remove_file(&temp_path);
            }
            Error::io(&temp_path, e)
        })?;
        Ok(PartialFile {
            final_path: final_path.to_path_buf(),
            slot,
            temp_path,
            file: second,
            error: FirstError::default(),
            committed: false,
            keep,
            writeback: Writeback::default(),
        })
    }

    /// Creates `FINAL.partial`, registered for removal on a fatal signal. Write
    /// through a `BufWriter` only if its final flush is checked (`into_inner`);
    /// otherwise use [`create_checked`], whose file keeps the error for the commit.
    ///
    /// [`create_checked`]: PartialFile::create_checked
    pub fn create(final_path: &Path) -> Result<(PartialFile, fs::File)> {
        let temp_path = partial_path(final_path);
        // Registered before the file exists: a fatal signal between creating
        // and registering it would leave it behind (the likely cause of one
        // failure of tests/hardening.rs class 8 under load, which signals as
        // soon as the file appears). Unlinking a name not yet created is harmless.
        let slot = register(&temp_path);
        let file = fs::File::create(&temp_path).map_err(|e| {
            if let Some(s) = slot {
                unregister(s);
            }
            Error::io(&temp_path, e)
        })?;
        Ok((Self::new(final_path, temp_path, &file, slot, false)?, file))
    }

    /// [`create`], writing through an [`OutputFile`] that records its first error
    /// (also one met by a `BufWriter` flushing as it drops), so that
    /// [`commit`] fails on it.
    ///
    /// [`create`]: PartialFile::create
    /// [`commit`]: PartialFile::commit
    pub fn create_checked(final_path: &Path) -> Result<(PartialFile, OutputFile)> {
        let (p, file) = Self::create(final_path)?;
        let error = p.error.clone();
        Ok((p, OutputFile { file, error }))
    }

    /// Opens the partial file of a resumable render for reading and writing,
    /// creating it if missing but keeping what it holds. It is *not* registered for
    /// removal on a fatal signal, nor removed on drop: a killed render continues
    /// from it (`--resume`).
    pub fn open_resumable(final_path: &Path) -> Result<(PartialFile, fs::File)> {
        let temp_path = partial_path(final_path);
        let file = fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&temp_path)
            .map_err(|e| Error::io(&temp_path, e))?;
        Ok((Self::new(final_path, temp_path, &file, None, true)?, file))
    }

    /// The temporary name being written.
    pub fn temp_path(&self) -> &Path {
        &self.temp_path
    }

    /// Tells how far the file has been written (the end of what the sink has
    /// handed to the kernel); every [`WRITEBACK_STEP`] bytes this starts a
    /// background sync of it (see the module notes).
    pub fn written(&mut self, end: u64) {
        self.written_step(end, WRITEBACK_STEP);
    }

    fn written_step(&mut self, end: u64, step: u64) {
        self.writeback.request(&self.file, end, step);
    }

    /// Checks that every write succeeded, syncs the file to disk and renames it
    /// into place. Any failure is an I/O error naming the output path, and the
    /// partial file is removed.
    pub fn commit(mut self) -> Result<()> {
        let background = self.writeback.finish();
        let recorded = self.error.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some((kind, msg)) = recorded {
            return Err(Error::io(&self.final_path, io::Error::new(kind, msg)));
        }
        background.map_err(|e| Error::io(&self.final_path, e))?;
        self.file
            .sync_all()
            .map_err(|e| Error::io(&self.final_path, e))?;
        fs::rename(&self.temp_path, &self.final_path)
            .map_err(|e| Error::io(&self.final_path, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        // Not left running against a file about to be removed; its error, if any,
        // no longer matters.
        let _ = self.writeback.finish();
        if let Some(slot) = self.slot.take() {
            unregister(slot);
        }
        if !self.committed && !self.keep {
            let _ = fs::remove_file(&self.temp_path);
        }
    }
}

/// Registered temporary paths, as C strings a signal handler can unlink without
/// locking or allocating (both forbidden in a handler). Null = free slot.
const SLOTS: usize = 64;
static REGISTRY: [AtomicPtr<libc::c_char>; SLOTS] =
    [const { AtomicPtr::new(std::ptr::null_mut()) }; SLOTS];

fn register(path: &Path) -> Option<usize> {
    use std::os::unix::ffi::OsStrExt;
    let c = CString::new(path.as_os_str().as_bytes()).ok()?.into_raw();
    for (i, slot) in REGISTRY.iter().enumerate() {
        if slot
            .compare_exchange(std::ptr::null_mut(), c, Ordering::AcqRel, Ordering::Relaxed)
            .is_ok()
        {
            return Some(i);
        }
    }
    // Registry full (64 outputs at once): no signal cleanup for this one.
    // SAFETY: `c` came from `into_raw` above and was not stored.
    drop(unsafe { CString::from_raw(c) });
    None
}

fn unregister(slot: usize) {
    let c = REGISTRY[slot].swap(std::ptr::null_mut(), Ordering::AcqRel);
    if !c.is_null() {
        // SAFETY: every non-null pointer in the registry came from `into_raw`.
        drop(unsafe { CString::from_raw(c) });
    }
}

/// Unlinks every registered partial file. Async-signal-safe (atomic loads and
/// `unlink(2)` only).
pub fn remove_registered_partials() {
    for slot in &REGISTRY {
        let c = slot.load(Ordering::Acquire);
        if !c.is_null() {
            // SAFETY: a registered pointer is a valid NUL-terminated string until
            // it is swapped out; unlink does not keep it.
            unsafe {
                libc::unlink(c);
            }
        }
    }
}

/// Installs handlers for the signals that end a render — SIGINT, SIGTERM, SIGHUP,
/// SIGQUIT and SIGABRT — which remove the registered partial files and then take
/// the signal's default action (so the exit status still says which signal). Also
/// ignores SIGXFSZ, so that exceeding a file-size limit is a write error (EFBIG)
/// the render reports, not a silent kill. For programs (the CLI), not libraries.
pub fn install_signal_cleanup() -> Result<()> {
    use signal_hook::consts::signal::{SIGABRT, SIGHUP, SIGINT, SIGQUIT, SIGTERM};
    for sig in [SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGABRT] {
        // SAFETY: the action only does async-signal-safe things: atomic loads,
        // unlink, and signal-hook's own default-action emulation.
        unsafe {
            signal_hook::low_level::register(sig, move || {
                remove_registered_partials();
                let _ = signal_hook::low_level::emulate_default_handler(sig);
            })
        }
        .map_err(|e| Error::Render(format!("cannot install signal handlers: {e}")))?;
    }
    // SAFETY: setting a signal's disposition to ignore is always sound.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn registered(path: &Path) -> bool {
        use std::os::unix::ffi::OsStrExt;
        REGISTRY.iter().any(|slot| {
            let c = slot.load(Ordering::Acquire);
            // SAFETY: registered pointers are valid C strings (this test's own
            // stay registered while it looks).
            !c.is_null()
                && unsafe { std::ffi::CStr::from_ptr(c) }.to_bytes() == path.as_os_str().as_bytes()
        })
    }

    /// (The signal path itself is tested on the CLI, in tests/hardening.rs: a
    /// unit test may not unlink the partial files of tests running beside it.)
    #[test]
    fn partials_are_registered_unless_kept_and_recorded_errors_fail_the_commit() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.png");
        let (p, mut f) = PartialFile::create_checked(&out).unwrap();
        f.write_all(b"x").unwrap();
        assert!(registered(p.temp_path()));
        let temp = p.temp_path().to_path_buf();
        drop(p);
        assert!(!registered(&temp) && !temp.exists());
        // A resumable one is not registered and survives its drop.
        let (p, _f) = PartialFile::open_resumable(&out).unwrap();
        let temp = p.temp_path().to_path_buf();
        assert!(!registered(&temp));
        drop(p);
        assert!(temp.exists());
        fs::remove_file(&temp).unwrap();
        // A recorded error fails the commit without a file under the final name.
        let (p, f) = PartialFile::create_checked(&out).unwrap();
        let _ = f.note::<()>(Err(io::Error::other("disk full")));
        let e = p.commit().unwrap_err().to_string();
        assert!(e.contains("a.png") && e.contains("disk full"), "{e}");
        assert!(!out.exists());
        assert!(!dir.path().join("a.png.partial").exists());
        // A clean one commits.
        let (p, mut f) = PartialFile::create_checked(&out).unwrap();
        f.write_all(b"ok").unwrap();
        drop(f);
        p.commit().unwrap();
        assert_eq!(fs::read(&out).unwrap(), b"ok");
    }

    /// Background syncs run as the file grows, and the committed bytes are the
    /// bytes written, whatever the syncs overlapped.
    #[test]
    fn background_writeback_syncs_as_the_file_grows_and_changes_no_byte() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.exr");
        let (mut p, mut f) = PartialFile::create_checked(&out).unwrap();
        let mut expect = Vec::new();
        for k in 0..40u32 {
            let chunk: Vec<u8> = (0..4096u32).map(|i| (i * 7 + k) as u8).collect();
            f.write_all(&chunk).unwrap();
            expect.extend_from_slice(&chunk);
            p.written_step(expect.len() as u64, 16 << 10);
            assert_eq!(p.writeback.worker.is_some(), expect.len() >= 16 << 10);
        }
        assert_eq!(p.writeback.requested, 40 * 4096);
        drop(f);
        p.commit().unwrap();
        assert_eq!(fs::read(&out).unwrap(), expect);
        // Below one step no thread starts.
        let (mut p, _f) = PartialFile::create_checked(&out).unwrap();
        p.written(1 << 20);
        assert!(p.writeback.worker.is_none());
    }
}
