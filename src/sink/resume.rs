//! The journal of a resumable render (`--resume`): which strips of the output are
//! safely on disk, so that a render killed at any point restarts where it stopped.
//!
//! A resumable sink appends its output to a data file (the EXR partial file itself:
//! chunks in increasing y; for PNG, whose single deflate stream cannot be resumed,
//! the encoded rows in a side file compressed at the end) and, each time the data
//! ends on a strip boundary, flushes it and appends a record to the journal
//! `NAME.resume`:
//!
//! ```text
//! header  56 B: "SCANRENDERRESUME", u32 version 1, 32-byte key, u32 CRC-32 of the 52 before
//! record  20 B: u32 rows done, u64 data length, u32 CRC-32 of the data since the last
//!               record, u32 CRC-32 of the record's first 16 bytes
//! ```
//!
//! The key is the fingerprint of the scene, settings and output encoding; a
//! different one refuses to resume. Records are written after their data reached
//! the file, one `write` each, so a SIGKILL leaves at most data past the last
//! record, which a resume cuts off. Anything else — a short or damaged header or
//! record, data shorter than recorded or whose checksum differs — is a damaged
//! resume state: reported (exit 2), never guessed around.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::fingerprint::Fingerprint;

const MAGIC: &[u8; 16] = b"SCANRENDERRESUME";
const VERSION: u32 = 1;
const HEADER_LEN: usize = 56;
const RECORD_LEN: usize = 20;

/// `NAME.resume` for `NAME`.
pub fn journal_path(final_path: &Path) -> PathBuf {
    let mut name = final_path.as_os_str().to_owned();
    name.push(".resume");
    PathBuf::from(name)
}

/// An open journal, appending records.
pub struct Journal {
    file: File,
    path: PathBuf,
    /// CRC-32 of the data written since the last record.
    crc: crc32fast::Hasher,
}

/// Where a resumed data file stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resumed {
    /// Output rows whose data is complete.
    pub rows: u32,
    /// Length of the data file holding them (the file is cut to it).
    pub data_len: u64,
}

/// A damaged resume state: `path` (the journal or the data file) says `what`.
fn damaged(path: &Path, journal: &Path, data: &Path, what: impl std::fmt::Display) -> Error {
    Error::Usage(format!(
        "{}: {what}; cannot resume (delete {} and {} to start over)",
        path.display(),
        journal.display(),
        data.display()
    ))
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

impl Journal {
    /// Opens the journal at `path` for the data file `data` (open for reading and
    /// writing), or starts a new one. A new journal means a fresh start: `data` is
    /// cut to nothing and the caller writes its prefix. An existing one must carry
    /// `key`, its records must be whole and their data present with matching
    /// checksums, and the data must begin with `prefix` (the EXR header) followed
    /// by `skip` bytes that are not checked (the EXR offset table, which a render
    /// killed while renaming its finished file has filled in already); `data` is
    /// then cut to the last record and positioned at its end.
    pub fn open(
        path: &Path,
        key: &Fingerprint,
        data: &mut File,
        data_path: &Path,
        prefix: &[u8],
        skip: u64,
    ) -> Result<(Journal, Resumed)> {
        let fresh = Resumed {
            rows: 0,
            data_len: 0,
        };
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                data.set_len(0).map_err(|e| Error::io(data_path, e))?;
                data.seek(SeekFrom::Start(0))
                    .map_err(|e| Error::io(data_path, e))?;
                let mut file = File::create(path).map_err(|e| Error::io(path, e))?;
                let mut head = Vec::with_capacity(HEADER_LEN);
                head.extend_from_slice(MAGIC);
                head.extend_from_slice(&VERSION.to_le_bytes());
                head.extend_from_slice(&key.0);
                head.extend_from_slice(&crc32fast::hash(&head).to_le_bytes());
                file.write_all(&head).map_err(|e| Error::io(path, e))?;
                let j = Journal {
                    file,
                    path: path.to_path_buf(),
                    crc: crc32fast::Hasher::new(),
                };
                return Ok((j, fresh));
            }
            Err(e) => return Err(Error::io(path, e)),
        };
        let damaged = |p: &Path, what: String| damaged(p, path, data_path, what);
        if bytes.len() < HEADER_LEN {
            return Err(damaged(
                path,
                format!(
                    "resume file truncated ({} bytes, header is {HEADER_LEN})",
                    bytes.len()
                ),
            ));
        }
        if &bytes[..16] != MAGIC {
            return Err(damaged(path, "not a scanrender resume file".into()));
        }
        if u32_at(&bytes, 52) != crc32fast::hash(&bytes[..52]) {
            return Err(damaged(
                path,
                "resume file corrupt (header checksum)".into(),
            ));
        }
        if u32_at(&bytes, 16) != VERSION {
            return Err(damaged(
                path,
                "resume file of another scanrender version".into(),
            ));
        }
        if bytes[20..52] != key.0 {
            return Err(Error::Usage(format!(
                "{}: this interrupted render was started with a different scene or settings \
                 (scene file, referenced files, options or output format); resume it with the \
                 same ones, or delete {} and {} to start over",
                path.display(),
                path.display(),
                data_path.display()
            )));
        }
        let body = &bytes[HEADER_LEN..];
        if body.len() % RECORD_LEN != 0 {
            return Err(damaged(
                path,
                format!(
                    "resume file truncated (a record of {} bytes where records are {RECORD_LEN})",
                    body.len() % RECORD_LEN
                ),
            ));
        }
        let data_size = data.metadata().map_err(|e| Error::io(data_path, e))?.len();
        let mut at = fresh;
        data.seek(SeekFrom::Start(0))
            .map_err(|e| Error::io(data_path, e))?;
        let mut reader = std::io::BufReader::with_capacity(1 << 20, &mut *data);
        let mut head = vec![0u8; prefix.len()];
        if !body.is_empty() {
            if data_size < prefix.len() as u64 + skip || reader.read_exact(&mut head).is_err() {
                return Err(damaged(
                    data_path,
                    "partial output truncated (no header)".into(),
                ));
            }
            if head != prefix {
                return Err(damaged(
                    data_path,
                    "partial output corrupt (header differs)".into(),
                ));
            }
            std::io::copy(&mut (&mut reader).take(skip), &mut std::io::sink())
                .map_err(|e| Error::io(data_path, e))?;
            at.data_len = prefix.len() as u64 + skip;
        }
        let mut buf = vec![0u8; 1 << 20];
        for (i, rec) in body.chunks_exact(RECORD_LEN).enumerate() {
            if u32_at(rec, 16) != crc32fast::hash(&rec[..16]) {
                return Err(damaged(path, format!("resume file corrupt (record {i})")));
            }
            let rows = u32_at(rec, 0);
            let len = u64::from_le_bytes(rec[4..12].try_into().expect("8 bytes"));
            if rows <= at.rows && i > 0 || len < at.data_len {
                return Err(damaged(
                    path,
                    format!("resume file corrupt (record {i} goes back)"),
                ));
            }
            if len > data_size {
                return Err(damaged(
                    data_path,
                    format!(
                        "partial output truncated: {data_size} bytes, the resume file records {len}"
                    ),
                ));
            }
            let mut crc = crc32fast::Hasher::new();
            let mut left = len - at.data_len;
            while left > 0 {
                let n = left.min(buf.len() as u64) as usize;
                reader
                    .read_exact(&mut buf[..n])
                    .map_err(|e| Error::io(data_path, e))?;
                crc.update(&buf[..n]);
                left -= n as u64;
            }
            if crc.finalize() != u32_at(rec, 12) {
                return Err(damaged(
                    data_path,
                    format!("partial output corrupt (checksum of the data up to row {rows})"),
                ));
            }
            at = Resumed {
                rows,
                data_len: len,
            };
        }
        drop(reader);
        // Data past the last record is the strip being written when the render
        // stopped: cut it off.
        data.set_len(at.data_len)
            .map_err(|e| Error::io(data_path, e))?;
        data.seek(SeekFrom::Start(at.data_len))
            .map_err(|e| Error::io(data_path, e))?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let j = Journal {
            file,
            path: path.to_path_buf(),
            crc: crc32fast::Hasher::new(),
        };
        Ok((j, at))
    }

    /// Notes bytes appended to the data file since the last record.
    pub fn wrote(&mut self, bytes: &[u8]) {
        self.crc.update(bytes);
    }

    /// Records that the data file, already flushed to `data_len` bytes, holds the
    /// output's first `rows` rows.
    pub fn checkpoint(&mut self, rows: u32, data_len: u64) -> Result<()> {
        let crc = std::mem::take(&mut self.crc).finalize();
        let mut rec = [0u8; RECORD_LEN];
        rec[0..4].copy_from_slice(&rows.to_le_bytes());
        rec[4..12].copy_from_slice(&data_len.to_le_bytes());
        rec[12..16].copy_from_slice(&crc.to_le_bytes());
        let c = crc32fast::hash(&rec[..16]);
        rec[16..20].copy_from_slice(&c.to_le_bytes());
        self.file
            .write_all(&rec)
            .map_err(|e| Error::io(&self.path, e))
    }

    /// The render is complete: the journal goes.
    pub fn remove(self) -> Result<()> {
        drop(self.file);
        std::fs::remove_file(&self.path).map_err(|e| Error::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let d = tempfile::tempdir().unwrap();
        let (j, p) = (d.path().join("o.resume"), d.path().join("o.partial"));
        (d, j, p)
    }

    fn open_data(p: &Path) -> File {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(p)
            .unwrap()
    }

    /// Writes a prefix and three checkpointed pieces, then some unrecorded bytes.
    fn write_some(jp: &Path, dp: &Path, key: &Fingerprint) {
        let mut data = open_data(dp);
        let (mut j, r) = Journal::open(jp, key, &mut data, dp, b"HE", 2).unwrap();
        assert_eq!(r.rows, 0);
        data.write_all(b"HEAD").unwrap();
        let mut len = 4;
        for k in 1..=3u32 {
            let piece = vec![k as u8; 100];
            data.write_all(&piece).unwrap();
            j.wrote(&piece);
            len += 100;
            j.checkpoint(k * 16, len).unwrap();
        }
        data.write_all(b"torn strip").unwrap();
    }

    #[test]
    fn resumes_at_the_last_record_and_cuts_the_rest() {
        let (_d, jp, dp) = setup();
        let key = Fingerprint([1; 32]);
        write_some(&jp, &dp, &key);
        let mut data = open_data(&dp);
        let (_j, r) = Journal::open(&jp, &key, &mut data, &dp, b"HE", 2).unwrap();
        assert_eq!(
            r,
            Resumed {
                rows: 48,
                data_len: 304
            }
        );
        assert_eq!(std::fs::metadata(&dp).unwrap().len(), 304);
    }

    #[test]
    fn refuses_other_keys_and_damage() {
        let (_d, jp, dp) = setup();
        let key = Fingerprint([1; 32]);
        write_some(&jp, &dp, &key);
        let try_open = |k: &Fingerprint| {
            let mut data = open_data(&dp);
            match Journal::open(&jp, k, &mut data, &dp, b"HE", 2) {
                Ok(_) => String::new(),
                Err(e) => {
                    assert_eq!(e.exit_code(), 2);
                    e.to_string()
                }
            }
        };
        assert!(try_open(&Fingerprint([2; 32])).contains("different scene or settings"));
        let good = std::fs::read(&jp).unwrap();
        // A journal cut inside a record, or inside its header.
        std::fs::write(&jp, &good[..good.len() - 3]).unwrap();
        assert!(try_open(&key).contains("truncated"), "{}", try_open(&key));
        std::fs::write(&jp, &good[..30]).unwrap();
        assert!(try_open(&key).contains("truncated"));
        // A flipped bit in a record.
        let mut bad = good.clone();
        bad[HEADER_LEN + RECORD_LEN + 5] ^= 1;
        std::fs::write(&jp, &bad).unwrap();
        assert!(try_open(&key).contains("corrupt"));
        std::fs::write(&jp, &good).unwrap();
        // Data damaged, then data cut short of what is recorded.
        let mut d = std::fs::read(&dp).unwrap();
        d[150] ^= 1;
        std::fs::write(&dp, &d).unwrap();
        assert!(try_open(&key).contains("corrupt"));
        d[150] ^= 1;
        std::fs::write(&dp, &d[..250]).unwrap();
        assert!(try_open(&key).contains("truncated"));
        assert_eq!(
            std::fs::metadata(&dp).unwrap().len(),
            250,
            "nothing was cut"
        );
    }
}
