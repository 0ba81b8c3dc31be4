//! Reading the files a user names (a scene, a recording, a URDF) as what they must be:
//! regular files of a bounded size. A FIFO named as a scene used to hang `check` and
//! `run`, `/dev/zero` was read until memory ran out, and a directory or a device was
//! reported as "no such file": here each is refused at once, saying what was found. And
//! the files a run writes ([`create_output`]) are its own: never written through a link.

use std::io::Read;
use std::path::{Path, PathBuf};

/// What a file turned out to be, when it is not a regular file of a bounded size.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileError {
    /// The path as given.
    pub path: PathBuf,
    /// The line and column of the fault in the file, when it has a place.
    pub at: Option<(usize, usize)>,
    /// What was found, and what would be right.
    pub message: String,
}

impl FileError {
    /// What follows the path in the message: `: is a FIFO ...` or `:2:6: not UTF-8 ...`.
    pub fn after_path(&self) -> String {
        match self.at {
            Some((line, col)) => format!(":{line}:{col}: {}", self.message),
            None => format!(": {}", self.message),
        }
    }
}

impl core::fmt::Display for FileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}{}", self.path.display(), self.after_path())
    }
}

impl std::error::Error for FileError {}

/// The bound of a scene file, bytes: a scene is a page of TOML.
pub const SCENE_LIMIT: u64 = 16 << 20;
/// The bound of a recording (CSV of operator commands), bytes: ten hours at 100 Hz.
pub const RECORDING_LIMIT: u64 = 256 << 20;
/// The bound of a URDF file, bytes: the largest robot descriptions are a few MB.
pub const URDF_LIMIT: u64 = 32 << 20;
/// Most bytes of a file a plugin parameter names (`ParamType::File`): a robot
/// description, a map; the plugin may bound its own kind of file lower.
pub const PARAM_FILE_LIMIT: u64 = 64 << 20;
/// The bound of a run's log read back (run.mcap), bytes.
pub const LOG_LIMIT: u64 = 16 << 30;

#[cfg(target_os = "linux")]
const O_NONBLOCK: i32 = 0o4000;
#[cfg(all(unix, not(target_os = "linux")))]
const O_NONBLOCK: i32 = 0x0004;

/// The kind of a file that is not a regular one, for messages (`a FIFO (named pipe)`).
pub fn kind(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// Opens `path` for reading as a regular file of at most `limit` bytes (`what` names it
/// in messages: "scene", "recording"). The open does not block (a FIFO with no writer
/// would), and the type is checked on the opened file, not on the path beforehand, so a
/// file swapped in between cannot slip through.
pub fn open_regular(path: &Path, limit: u64, what: &str) -> Result<std::fs::File, FileError> {
    let err = |message: String| FileError {
        path: path.to_path_buf(),
        at: None,
        message,
    };
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.custom_flags(O_NONBLOCK);
    }
    let file = opts
        .open(path)
        .map_err(|e| err(format!("cannot open the {what}: {e}")))?;
    let meta = file
        .metadata()
        .map_err(|e| err(format!("cannot read the {what}'s metadata: {e}")))?;
    if !meta.is_file() {
        return Err(err(format!(
            "is {}, not a {what} file: name a regular file",
            kind(&meta.file_type())
        )));
    }
    if meta.len() > limit {
        return Err(err(format!(
            "is {} bytes, over the {} bytes a {what} may have",
            meta.len(),
            limit
        )));
    }
    Ok(file)
}

/// Reads `path` whole as [`open_regular`] opens it, and never more than `limit` bytes
/// (a file that grows while it is read stops at the bound).
pub fn read_regular(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>, FileError> {
    let file = open_regular(path, limit, what)?;
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| FileError {
            path: path.to_path_buf(),
            at: None,
            message: format!("reading the {what}: {e}"),
        })?;
    if bytes.len() as u64 > limit {
        return Err(FileError {
            path: path.to_path_buf(),
            at: None,
            message: format!("grew past the {limit} bytes a {what} may have while it was read"),
        });
    }
    Ok(bytes)
}

/// Creates `path` for writing as a new regular file: an old file or a symbolic link
/// planted at the path is removed first (a link itself, never what it points to), and the
/// file is created with `create_new` (O_CREAT | O_EXCL, which never follows a link), so a
/// run writes only into its own files: a `timing.csv` link to another file once had that
/// file overwritten. Anything else at the path (a directory, a device, a FIFO) is refused
/// and left alone.
pub fn create_output(path: &Path) -> std::io::Result<std::fs::File> {
    match std::fs::symlink_metadata(path) {
        // An old output or a planted link: removed (the link itself).
        Ok(m) if m.is_file() || m.file_type().is_symlink() => std::fs::remove_file(path)?,
        // A directory, a device, a FIFO: never removed (`--dump-qp /dev/null` must not
        // take /dev/null away), refused.
        Ok(m) => {
            return Err(std::io::Error::other(format!(
                "{} is {}, not an output file",
                path.display(),
                kind(&m.file_type())
            )))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
}

/// Writes `bytes` to `path` as [`create_output`] creates it.
pub fn write_output(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = create_output(path)?;
    f.write_all(bytes)?;
    f.flush()
}

/// The line and column (1-based, in characters) of byte `offset` of `bytes`.
pub fn line_col(bytes: &[u8], offset: usize) -> (usize, usize) {
    let before = &bytes[..offset.min(bytes.len())];
    let line = before.iter().filter(|b| **b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|b| *b == b'\n')
        .map_or(0, |i| i + 1);
    let col = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, col)
}

/// Reads `path` as UTF-8 text ([`read_regular`]); invalid UTF-8 is refused at the line
/// and column of its first bad byte.
pub fn read_text(path: &Path, limit: u64, what: &str) -> Result<String, FileError> {
    let bytes = read_regular(path, limit, what)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let (line, col) = line_col(e.as_bytes(), at);
        FileError {
            path: path.to_path_buf(),
            at: Some((line, col)),
            message: format!(
                "the {what} is not UTF-8 text (byte 0x{:02X} at offset {at})",
                e.as_bytes()[at]
            ),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_count_characters() {
        let b = "ab\ncé\nx".as_bytes();
        assert_eq!(line_col(b, 0), (1, 1));
        assert_eq!(line_col(b, 3), (2, 1));
        assert_eq!(line_col(b, 6), (2, 3));
        assert_eq!(line_col(b, 7), (3, 1));
    }

    #[test]
    fn devices_directories_and_oversized_files_are_refused_by_what_they_are() {
        let e = read_regular(Path::new("/dev/zero"), 100, "scene").unwrap_err();
        assert!(e.message.contains("character device"), "{e}");
        let e = read_regular(Path::new("/"), 100, "scene").unwrap_err();
        assert!(e.message.contains("a directory"), "{e}");
        let dir = std::env::temp_dir().join(format!("fulcrum-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; 101]).unwrap();
        let e = read_regular(&big, 100, "scene").unwrap_err();
        assert!(e.message.contains("101 bytes, over the 100"), "{e}");
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, b"a = 1\nb = \"\xff\"\n").unwrap();
        let e = read_text(&bad, 100, "scene").unwrap_err();
        assert_eq!(e.at, Some((2, 6)), "{e}");
        assert!(
            e.to_string()
                .contains("bad.toml:2:6: the scene is not UTF-8"),
            "{e}"
        );
        // An output never replaces what is not a file or a link.
        let e = create_output(Path::new("/dev/null")).unwrap_err();
        assert!(e.to_string().contains("a character device"), "{e}");
        assert!(Path::new("/dev/null").exists());
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink(&big, &link).unwrap();
        write_output(&link, b"x").unwrap();
        assert_eq!(
            std::fs::read(&big).unwrap().len(),
            101,
            "written through the link"
        );
        assert_eq!(std::fs::read(&link).unwrap(), b"x");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
