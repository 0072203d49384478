//! Bounded reads of the files a user names or hands over (photographs,
//! layouts files, experiment files, consent texts, preview images,
//! manifests, stimulus images): only regular files, and never more than a
//! stated number of bytes. The one reader of such files.
//!
//! A length taken from the file system is not a bound: `/proc` files report
//! 0 bytes, `/dev/zero` never ends and a FIFO blocks the reader until
//! someone writes to it. So the kind of file is checked before it is opened
//! (opening a FIFO for reading blocks) and again on the file opened, the
//! bound is applied to what is read, and what is read must be as long as
//! the file's size says (a `/proc` file's is 0).
//!
//! ```
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("consent.md");
//! std::fs::write(&path, "I agree.")?;
//! assert_eq!(texsearch::bounded::read_text(&path, 64).unwrap(), "I agree.");
//! assert!(texsearch::bounded::read_text(&path, 3).is_err());
//! assert!(texsearch::bounded::read_file(std::path::Path::new("/dev/zero"), 64).is_err());
//! # Ok::<(), std::io::Error>(())
//! ```

use std::io::Read;
use std::path::Path;

/// The bytes of the regular file at `path`, at most `max_bytes` of them.
///
/// # Errors
/// What went wrong, in words, without the path (the caller names it): the
/// file cannot be opened or read, is not a regular file, or holds more than
/// `max_bytes`.
pub fn read_file(path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    read(path, max_bytes).map_err(|e| e.to_string())
}

/// [`read_file`] for callers whose errors carry an [`std::io::Error`]: a
/// missing file stays [`std::io::ErrorKind::NotFound`]; the refusals of
/// this module are [`std::io::ErrorKind::InvalidData`] with the words of
/// [`read_file`].
///
/// # Errors
/// As [`read_file`].
pub fn read(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let refuse = |message: String| std::io::Error::new(std::io::ErrorKind::InvalidData, message);
    let not_regular = || refuse("not a regular file".to_string());
    if !std::fs::metadata(path)?.is_file() {
        return Err(not_regular());
    }
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular());
    }
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(refuse(format!("larger than {max_bytes} bytes")));
    }
    // A file on disk holds the bytes its size says; a /proc or /sys file
    // reports 0 (or a page) and holds whatever the kernel makes of it.
    if bytes.len() as u64 != meta.len() {
        return Err(refuse(format!(
            "not a file on disk (its size is given as {} bytes but {} were read: a /proc or \
             /sys file, or one written to while it was read)",
            meta.len(),
            bytes.len()
        )));
    }
    Ok(bytes)
}

/// The UTF-8 text of the regular file at `path`, at most `max_bytes` long.
///
/// # Errors
/// As [`read_file`], and text that is not UTF-8.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String, String> {
    String::from_utf8(read_file(path, max_bytes)?).map_err(|e| format!("not UTF-8 text: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_files_devices_and_folders_are_refused_and_the_bound_is_on_the_bytes() {
        // /proc/self/environ reports 0 bytes but holds the environment.
        let err = read_file(Path::new("/proc/self/environ"), 1 << 20).unwrap_err();
        assert!(err.contains("not a file on disk"), "{err}");
        assert!(read_file(Path::new("/dev/zero"), 1 << 20).is_err());
        assert!(read_file(Path::new("/tmp"), 1 << 20).is_err());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        std::fs::write(&path, [0u8; 10]).unwrap();
        assert_eq!(read_file(&path, 10).unwrap().len(), 10);
        assert_eq!(read_file(&path, 9).unwrap_err(), "larger than 9 bytes");
        assert_eq!(
            read(&dir.path().join("gone"), 9).unwrap_err().kind(),
            std::io::ErrorKind::NotFound
        );
        assert_eq!(
            read(Path::new("/dev/zero"), 9).unwrap_err().kind(),
            std::io::ErrorKind::InvalidData
        );
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(read_text(&path, 10).unwrap_err().contains("not UTF-8"));
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        let status = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .expect("mkfifo runs");
        assert!(status.success());
        assert_eq!(read_file(&fifo, 64).unwrap_err(), "not a regular file");
    }
}
