//! A log's bytes from its path: only a regular file is opened (a FIFO would block the
//! open, a device like /dev/zero would be read until memory runs out), only up to
//! [`MAX_LOG_BYTES`], and only an MCAP file is read on.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::format::MAGIC;

/// The largest log [`crate::read`] and [`crate::repair`] take, 16 GiB: they hold the file
/// in memory (a 10 h run at 100 Hz logs about 1.5 GB).
pub const MAX_LOG_BYTES: u64 = 16 << 30;

/// What a path is, when it is not a regular file.
#[cfg(unix)]
fn kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

#[cfg(not(unix))]
fn kind(meta: &std::fs::Metadata) -> &'static str {
    if meta.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// Checks that `meta` is a regular file of at most [`MAX_LOG_BYTES`].
fn check(path: &Path, meta: &std::fs::Metadata) -> Result<(), String> {
    if !meta.is_file() {
        return Err(format!(
            "{}: {}, not an MCAP log (a log is a regular file)",
            path.display(),
            kind(meta)
        ));
    }
    if meta.len() > MAX_LOG_BYTES {
        return Err(format!(
            "{}: {} bytes, more than the {} bytes (16 GiB, fulcrum_log::MAX_LOG_BYTES) a log may have",
            path.display(),
            crate::grouped(meta.len()),
            crate::grouped(MAX_LOG_BYTES)
        ));
    }
    Ok(())
}

/// The bytes of the regular file at `path`: its type and size are checked before it is
/// opened (from the path) and again after (from the open file, in case it was replaced),
/// and no more than the bound is read even if it grows meanwhile.
pub(crate) fn load(path: &Path) -> Result<Vec<u8>, String> {
    let io = |e: std::io::Error| format!("{}: {e}", path.display());
    check(path, &std::fs::metadata(path).map_err(io)?)?;
    let file = File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    check(path, &meta)?;
    let mut bytes = Vec::new();
    file.take(MAX_LOG_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_LOG_BYTES {
        return Err(format!(
            "{}: grew past {} bytes (fulcrum_log::MAX_LOG_BYTES) while it was read",
            path.display(),
            crate::grouped(MAX_LOG_BYTES)
        ));
    }
    Ok(bytes)
}

/// Bytes as hex and as text, for saying what a file holds: `7b 22 61 ... ("{"a...")`.
fn preview(bytes: &[u8]) -> String {
    let head = &bytes[..bytes.len().min(16)];
    let hex: Vec<String> = head.iter().map(|b| format!("{b:02x}")).collect();
    let text: String = head
        .iter()
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                b as char
            } else {
                '.'
            }
        })
        .collect();
    format!("{} (\"{text}\")", hex.join(" "))
}

/// Refuses bytes that do not start with the MCAP magic, saying what they are.
pub(crate) fn check_magic(bytes: &[u8]) -> Result<(), String> {
    if bytes.is_empty() {
        return Err("empty (0 bytes): not an MCAP log".into());
    }
    if bytes.len() < MAGIC.len() && MAGIC.starts_with(bytes) {
        return Err(format!(
            "{} bytes, the start of the MCAP magic and nothing more: a log cut before its first record",
            bytes.len()
        ));
    }
    if !bytes.starts_with(&MAGIC) {
        return Err(format!(
            "not an MCAP log: it starts with bytes {} where an MCAP file starts with {}",
            preview(bytes),
            preview(&MAGIC)
        ));
    }
    Ok(())
}
