//! Crash-consistent run outputs: CSV files that reach the disk in whole rows, a summary that
//! says "incomplete" until the run's stop replaces it, and an output folder that one run
//! owns at a time.
//!
//! kill -9 gives a process no chance to flush; what is on disk is what its last `write`
//! calls put there. A `BufWriter` writes whenever its 8 KiB fill, in the middle of a row,
//! so a killed run left a cut last row (9 kills in 10). [`RowWriter`] writes only at row
//! boundaries, so every row on disk is whole.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Bytes gathered before a write: large enough to keep syscalls rare at 1 kHz.
const CHUNK: usize = 64 * 1024;

/// A file written in whole lines: bytes are gathered and handed to the OS only when they
/// end with a newline (and at `flush`, which the callers call at row boundaries).
pub struct RowWriter {
    file: std::fs::File,
    buf: Vec<u8>,
    /// Bytes of whole rows on disk: after a failed write (a full disk) the file is cut
    /// back to it, so its last row is whole.
    whole: u64,
}

impl RowWriter {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, String> {
        let file = fulcrum_types::file::create_output(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(RowWriter {
            file,
            buf: Vec::with_capacity(2 * CHUNK),
            whole: 0,
        })
    }

    /// Whole rows' bytes on disk so far.
    pub fn bytes_written(&self) -> u64 {
        self.whole
    }
}

impl Write for RowWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        self.buf.extend_from_slice(data);
        if self.buf.len() >= CHUNK && self.buf.last() == Some(&b'\n') {
            self.flush()?;
        }
        Ok(data.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if !self.buf.is_empty() {
            // Whatever happens, the buffer is not written twice.
            let r = self.file.write_all(&self.buf);
            let n = self.buf.len() as u64;
            self.buf.clear();
            match r {
                Ok(()) => self.whole += n,
                Err(e) => {
                    // A write cut short (ENOSPC after part of the buffer): take the part
                    // back, so the file ends at its last whole row.
                    let _ = self.file.set_len(self.whole);
                    let _ =
                        std::io::Seek::seek(&mut self.file, std::io::SeekFrom::Start(self.whole));
                    return Err(e);
                }
            }
        }
        Ok(())
    }
}

/// The run's output folder, held for the run: refused when it holds another run's
/// summary.json, locked (flock) against a second run writing into it at the same time.
pub struct OutDir {
    /// The folder.
    pub path: PathBuf,
    _lock: std::fs::File,
}

impl OutDir {
    /// Creates or takes `path`.
    pub fn take(path: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(path)
            .map_err(|e| format!("{}: cannot create: {e}", path.display()))?;
        let lock_path = path.join(".fulcrum-run.lock");
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| format!("{}: {e}", lock_path.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::io::AsRawFd;
            // SAFETY: the descriptor of `lock`, open for the call.
            if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                return Err(format!(
                    "--out {}: another run is writing into it; wait for it, or choose another folder",
                    path.display()
                ));
            }
        }
        if path.join("summary.json").exists() {
            return Err(format!(
                "--out {}: it holds another run (summary.json); choose a new folder, or remove \
                 that one (a run never mixes its files with another's)",
                path.display()
            ));
        }
        Ok(OutDir {
            path: path.to_path_buf(),
            _lock: lock,
        })
    }

    /// Called when the run starts: until the run's stop replaces it, the summary says the
    /// run is not complete, so a run killed (kill -9, power loss) leaves it so.
    pub fn mark_started(&self) -> Result<(), String> {
        write_atomically(
            &self.path.join("summary.json"),
            "{\n  \"ended\": \"incomplete\",\n  \"ended_reason\": \"the run is going on, or was killed before its stop\"\n}\n",
        )
    }
}

/// Writes `path` through a temporary file and a rename: a reader (or a crash) sees the old
/// content or the new, never a cut one.
pub fn write_atomically(path: &Path, text: &str) -> Result<(), String> {
    let tmp = path.with_extension("json.tmp");
    let written = fulcrum_types::file::write_output(&tmp, text.as_bytes())
        .and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        // Nothing half-written stays behind (a full disk left summary.json.tmp).
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", path.display()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_reach_the_file_only_whole() {
        let dir = std::env::temp_dir().join(format!("fulcrum-rows-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.csv");
        let mut w = RowWriter::create(&p).unwrap();
        let row = "0.123456789,1.5,2.5,3.5,solved\n";
        let mut written = 0;
        for k in 0..100_000 {
            // A row in three pieces, as writeln! makes it.
            write!(w, "{k},").unwrap();
            write!(w, "{}", &row[..10]).unwrap();
            write!(w, "{}", &row[10..]).unwrap();
            written += 1;
            if k % 997 == 0 {
                // Whatever is on disk now ends at a row boundary.
                let on_disk = std::fs::read(&p).unwrap();
                assert!(on_disk.is_empty() || on_disk.last() == Some(&b'\n'));
            }
        }
        w.flush().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().count(), written);
        let out = dir.join("out");
        let a = OutDir::take(&out).unwrap();
        a.mark_started().unwrap();
        assert!(std::fs::read_to_string(out.join("summary.json"))
            .unwrap()
            .contains("incomplete"));
        let second = OutDir::take(&out).err().unwrap();
        assert!(
            second.contains("another run is writing into it"),
            "{second}"
        );
        drop(a);
        let third = OutDir::take(&out).err().unwrap();
        assert!(third.contains("it holds another run"), "{third}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
