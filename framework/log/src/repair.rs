//! Completing a killed run's log: its whole records kept byte for byte, then what
//! [`crate::RunLog::finish`] would have written (DataEnd, summary, footer), so that readers
//! which need the footer (Python's `make_reader`, viewers that seek) open it.

use std::fmt;
use std::fs::{self, OpenOptions};
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use crate::format::{self, Out, Summary};
use crate::scan::Scan;
use crate::{grouped, load};

/// What [`repair`] did.
#[derive(Clone, Debug, PartialEq)]
pub enum Repair {
    /// The log was complete: it was left as it was.
    Complete {
        /// Its messages.
        messages: u64,
    },
    /// A killed run's log, now complete: its first `kept` bytes as they were (every whole
    /// record of its data section), then `added` bytes (DataEnd, the summary section and
    /// the footer); the `dropped` bytes that followed the kept ones (the record the kill
    /// cut, or a cut summary) are gone.
    Completed {
        /// Bytes kept, from the start of the file.
        kept: u64,
        /// Bytes of the cut tail dropped.
        dropped: u64,
        /// Bytes written after the kept ones.
        added: u64,
        /// The messages kept.
        messages: u64,
    },
}

impl fmt::Display for Repair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Repair::Complete { messages } => write!(
                f,
                "complete already ({} messages): left as it was",
                grouped(*messages)
            ),
            Repair::Completed {
                kept,
                dropped,
                added,
                messages,
            } => write!(
                f,
                "repaired: {} bytes kept ({} messages), the {}-byte cut tail dropped, \
                 DataEnd, summary and footer added ({} bytes): now a complete MCAP file",
                grouped(*kept),
                grouped(*messages),
                grouped(*dropped),
                grouped(*added)
            ),
        }
    }
}

/// Completes the log at `path` if a kill cut it (no DataEnd, summary or footer; maybe a
/// cut last record): the new file is written beside it and renamed over it, so that the
/// log is at every moment the old file or the whole new one. Leaves a complete log as it
/// is. Refuses (and changes nothing) a damaged log, one that ends before its Header, and
/// one that grows while it is repaired (a run still writing it; the caller should not
/// repair a log that a run has open: `fulcrum report` checks the run folder's lock).
pub fn repair(path: &Path) -> Result<Repair, String> {
    let bytes = load::load(path)?;
    let at = |e: String| format!("{}: {e}", path.display());
    load::check_magic(&bytes).map_err(at)?;
    let s = Scan::run(&bytes, false);
    if s.complete {
        return Ok(Repair::Complete {
            messages: s.stats.messages,
        });
    }
    if let Some(d) = s.damage.first() {
        return Err(at(format!(
            "not repaired, the file is unchanged: {d} ({} damaged regions); a repair \
             completes a log that a kill cut, not a damaged one",
            s.damage.len()
        )));
    }
    if !s.header {
        return Err(at(
            "not repaired: the log ends before its Header record is whole; there is nothing to keep"
                .into(),
        ));
    }
    let kept = s.data_end.min(bytes.len());
    let tmp = temp_path(path);
    let written = write_completed(&tmp, path, &bytes[..kept], &s)
        .map_err(|e| at(format!("not repaired: {}: {e}", tmp.display())))
        .and_then(|added| {
            let now = fs::metadata(path).map_err(|e| at(e.to_string()))?.len();
            if now != bytes.len() as u64 {
                return Err(at(format!(
                    "not repaired: it changed while it was repaired ({} bytes, then {}): \
                     is a run still writing it?",
                    grouped(bytes.len() as u64),
                    grouped(now)
                )));
            }
            fs::rename(&tmp, path).map_err(|e| at(format!("not repaired: rename: {e}")))?;
            Ok(added)
        });
    let added = match written {
        Ok(added) => added,
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
    };
    // The rename itself reaches the disk with the folder (best effort: the repair is
    // done either way).
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        let _ = fs::File::open(dir).and_then(|d| d.sync_all());
    }
    Ok(Repair::Completed {
        kept: kept as u64,
        dropped: (bytes.len() - kept) as u64,
        added,
        messages: s.stats.messages,
    })
}

/// A name beside `path`, hidden, unique to this process.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "log".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.repair-{}", std::process::id()))
}

/// Writes `prefix` and the end of the log `s` describes into the new file `tmp` (with the
/// permissions of `original`), on disk when it returns; returns the bytes added.
fn write_completed(tmp: &Path, original: &Path, prefix: &[u8], s: &Scan) -> io::Result<u64> {
    let file = OpenOptions::new().write(true).create_new(true).open(tmp)?;
    file.set_permissions(fs::metadata(original)?.permissions())?;
    let mut out = Out::new(BufWriter::new(file));
    // The prefix passes through `Out`, which computes the data section's CRC.
    out.put(prefix)?;
    let summary = Summary {
        schemas: &s.schemas,
        channels: &s.channels,
        stats: &s.stats,
        metadata: &s.metadata_index,
    };
    format::write_end(&mut out, &summary)?;
    let added = out.pos - prefix.len() as u64;
    let file = out.w.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    Ok(added)
}
