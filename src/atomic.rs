//! Writing files so that a reader sees the old state or the new one, never
//! a mix, and a failure leaves no temporary file behind.
//!
//! Four shapes, one mechanism (write a hidden temporary beside the target,
//! fsync it, rename it into place, fsync the folder):
//!
//! - [`write_file`]: one file replaced atomically;
//! - [`write_files`]: several files in one folder; every temporary is
//!   written and fsync'ed before the first rename, and the files replaced
//!   are kept as hidden backups until the last rename has succeeded, so a
//!   full disk or a failure midway leaves every old file as it was;
//! - [`create_new`]: one file that must not exist yet (exclusive, via a hard
//!   link), for files that record a subject and may never be overwritten;
//! - [`StagedDir`]: a whole folder built in a hidden sibling and renamed into
//!   place at the end (stimulus sets, pilot runs, BIDS datasets).
//!
//! Files are created with the user's umask (mode `0666 & !umask`), as any
//! other program's files would be.
//!
//! ```
//! # let dir = tempfile::tempdir().unwrap();
//! use texsearch::atomic;
//! atomic::write_files(dir.path(), &[("a.csv", b"x\n"), ("b.json", b"{}\n")]).unwrap();
//! assert_eq!(std::fs::read(dir.path().join("a.csv")).unwrap(), b"x\n");
//! ```

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file-system operation that failed, with the path it was on.
///
/// Its message names the OS error once: the `io::Error` is part of the
/// message and deliberately not exposed as a `source`, so error chains do
/// not print it twice.
#[derive(Debug, thiserror::Error)]
#[error("{action} {path}: {error}")]
pub struct AtomicError {
    /// What was being done ("writing", "renaming into", …).
    pub action: &'static str,
    /// The file or folder it was done to.
    pub path: PathBuf,
    /// The OS error.
    pub error: std::io::Error,
}

impl AtomicError {
    fn new<'a>(
        action: &'static str,
        path: &'a Path,
    ) -> impl FnOnce(std::io::Error) -> AtomicError + 'a {
        move |error| AtomicError {
            action,
            path: path.to_path_buf(),
            error,
        }
    }

    /// Whether the failure was that a file which had to be new exists.
    #[must_use]
    pub fn is_already_exists(&self) -> bool {
        self.error.kind() == std::io::ErrorKind::AlreadyExists
    }
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn file_name_of(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".into())
}

/// A new hidden temporary in `folder`, named after `name`, holding `bytes`,
/// fsync'ed. It deletes itself when dropped unless persisted.
fn temporary_with(
    folder: &Path,
    name: &str,
    bytes: &[u8],
) -> Result<tempfile::NamedTempFile, AtomicError> {
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // The mode passed to open(2); the kernel applies the umask to it.
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut temp = builder
        .tempfile_in(folder)
        .map_err(AtomicError::new("creating a temporary file in", folder))?;
    let target = folder.join(name);
    temp.write_all(bytes)
        .and_then(|()| temp.as_file().sync_all())
        .map_err(AtomicError::new("writing", &target))?;
    Ok(temp)
}

/// Fsyncs a folder, so that renames and new entries in it are durable.
///
/// # Errors
/// The folder cannot be opened or synced.
pub fn sync_folder(folder: &Path) -> Result<(), AtomicError> {
    File::open(folder)
        .and_then(|f| f.sync_all())
        .map_err(AtomicError::new("syncing folder", folder))
}

/// Length of the random part tempfile puts in a temporary's name.
const TEMPORARY_RANDOM_CHARS: usize = 6;

/// Whether `file_name` is a temporary that [`write_file`] or
/// [`write_files`] makes for `name`: `.<name>.<6 letters or digits>.tmp`.
fn is_temporary_of(file_name: &str, name: &str) -> bool {
    file_name
        .strip_prefix(&format!(".{name}."))
        .and_then(|rest| rest.strip_suffix(".tmp"))
        .is_some_and(|random| {
            random.len() == TEMPORARY_RANDOM_CHARS
                && random.chars().all(|c| c.is_ascii_alphanumeric())
        })
}

/// Removes the temporaries of `path` that a write killed between creating
/// and renaming one left behind (a SIGKILL, a power cut): the files beside
/// it named as [`write_file`] names its temporaries, last modified more
/// than `older_than` ago (a live write holds its temporary for
/// milliseconds). Nothing else is touched. Returns the files removed.
///
/// # Errors
/// The folder cannot be listed, or a stale temporary cannot be removed.
pub fn remove_stale_temporaries(
    path: &Path,
    older_than: std::time::Duration,
) -> Result<Vec<PathBuf>, AtomicError> {
    let folder = folder_of(path);
    let name = file_name_of(path);
    let entries = match std::fs::read_dir(folder) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(AtomicError::new("listing", folder)(e)),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry.map_err(AtomicError::new("listing", folder))?;
        let file_name = entry.file_name();
        if !file_name
            .to_str()
            .is_some_and(|f| is_temporary_of(f, &name))
        {
            continue;
        }
        let stale = entry
            .metadata()
            .ok()
            .filter(std::fs::Metadata::is_file)
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > older_than);
        if stale {
            let temp = entry.path();
            std::fs::remove_file(&temp).map_err(AtomicError::new("removing", &temp))?;
            removed.push(temp);
        }
    }
    Ok(removed)
}

/// Replaces `path` with `bytes` atomically (creating its folder).
///
/// # Errors
/// Any write, fsync or rename failure; `path` then holds its old contents
/// (or does not exist) and no temporary is left.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), AtomicError> {
    let folder = folder_of(path);
    std::fs::create_dir_all(folder).map_err(AtomicError::new("creating folder", folder))?;
    let temp = temporary_with(folder, &file_name_of(path), bytes)?;
    temp.persist(path)
        .map_err(|e| AtomicError::new("renaming into", path)(e.error))?;
    sync_folder(folder)
}

/// Writes several files into `folder` (created if missing) all together:
/// every file goes to an fsync'ed temporary first, and only when all of
/// them are complete are they renamed into place, each existing file kept
/// as a hidden hard-linked backup until every rename has succeeded.
/// Returns the final paths, in the order given.
///
/// # Errors
/// Any write, fsync or rename failure. Files already renamed into place
/// are then put back as they were (old contents restored, new files
/// removed), so the folder holds the old state and no temporary or backup.
pub fn write_files(folder: &Path, files: &[(&str, &[u8])]) -> Result<Vec<PathBuf>, AtomicError> {
    std::fs::create_dir_all(folder).map_err(AtomicError::new("creating folder", folder))?;
    let temps = files
        .iter()
        .map(|(name, bytes)| temporary_with(folder, name, bytes))
        .collect::<Result<Vec<_>, _>>()?;
    // (final path, backup of the file it replaced) for every file placed.
    let mut placed: Vec<(PathBuf, Option<Backup>)> = Vec::with_capacity(files.len());
    for (temp, (name, _)) in temps.into_iter().zip(files) {
        let path = folder.join(name);
        let step = backup(folder, name, &path).and_then(|backup| {
            rename_into_place(temp, &path)?;
            Ok(backup)
        });
        match step {
            Ok(backup) => placed.push((path, backup)),
            Err(e) => {
                restore(placed);
                return Err(e);
            }
        }
    }
    sync_folder(folder)?;
    // Dropping the backups deletes them.
    Ok(placed.into_iter().map(|(path, _)| path).collect())
}

/// A hidden second name of a file about to be replaced; deleted when dropped.
type Backup = tempfile::NamedTempFile<()>;

/// Renames a complete temporary onto `path`, with a test-only hook that
/// makes a chosen rename fail (see the tests).
fn rename_into_place(temp: tempfile::NamedTempFile, path: &Path) -> Result<(), AtomicError> {
    #[cfg(test)]
    if tests::rename_should_fail(path) {
        return Err(AtomicError::new("renaming into", path)(
            std::io::Error::other("injected failure"),
        ));
    }
    temp.persist(path)
        .map(drop)
        .map_err(|e| AtomicError::new("renaming into", path)(e.error))
}

/// A hidden hard link (`.<name>.<random>.old`) of the file at `path` that is
/// about to be replaced; `None` if there is no file there. Where the file
/// system has no hard links the file is copied.
fn backup(folder: &Path, name: &str, path: &Path) -> Result<Option<Backup>, AtomicError> {
    match std::fs::symlink_metadata(path) {
        // A folder cannot be replaced by a file: the rename will fail.
        Ok(meta) if meta.is_dir() => return Ok(None),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(AtomicError::new("reading", path)(e)),
    }
    let prefix = format!(".{name}.");
    tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".old")
        .make_in(folder, |link| {
            std::fs::hard_link(path, link).or_else(|e| {
                if e.kind() == std::io::ErrorKind::AlreadyExists {
                    return Err(e);
                }
                let mut copy = std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(link)?;
                std::io::copy(&mut File::open(path)?, &mut copy)?;
                copy.sync_all()
            })
        })
        .map(Some)
        .map_err(AtomicError::new("keeping a backup of", path))
}

/// Undoes the renames of a failed [`write_files`], last first: each old
/// file is renamed back over its new one, and files that did not exist
/// before are removed. Best effort: the error being reported is the
/// failure that started it.
fn restore(placed: Vec<(PathBuf, Option<Backup>)>) {
    for (path, backup) in placed.into_iter().rev() {
        let _ = match backup {
            Some(old) => old.persist(&path).map(drop).map_err(|e| e.error),
            None => std::fs::remove_file(&path),
        };
    }
}

/// Creates `path` holding `bytes`, failing if it already exists (the file
/// appears complete or not at all: a hard link of an fsync'ed temporary).
///
/// # Errors
/// [`AtomicError::is_already_exists`] when `path` exists; any other write
/// failure. No temporary is left either way.
pub fn create_new(path: &Path, bytes: &[u8]) -> Result<(), AtomicError> {
    let folder = folder_of(path);
    let temp = temporary_with(folder, &file_name_of(path), bytes)?;
    temp.persist_noclobber(path)
        .map_err(|e| AtomicError::new("creating", path)(e.error))?;
    sync_folder(folder)
}

/// A folder built in a hidden staging sibling (`.<name>.partial-<pid>`) and
/// renamed into place by [`StagedDir::commit`]; dropped uncommitted, the
/// staging folder is removed, so a failed run leaves nothing.
#[derive(Debug)]
pub struct StagedDir {
    destination: PathBuf,
    staging: PathBuf,
    done: bool,
}

/// The staging and backup siblings of `destination` carry this tag and the
/// process id: `.<name>.<tag>-<pid>`.
fn sibling(path: &Path, tag: &str, pid: u32) -> PathBuf {
    path.with_file_name(format!(".{}.{tag}-{pid}", file_name_of(path)))
}

/// Whether the process `pid` is still running (Linux: `/proc/<pid>`).
/// Elsewhere every process counts as alive, so nothing is ever removed.
fn process_alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc");
    !proc_root.join("self").exists() || proc_root.join(pid.to_string()).exists()
}

impl StagedDir {
    /// Creates an empty staging folder beside `destination` (creating the
    /// destination's parent folders). Staging and backup folders left
    /// beside it by a process that no longer runs (a killed run) are
    /// removed first; their paths are returned so the caller can say so.
    ///
    /// # Errors
    /// The parent or the staging folder cannot be created.
    pub fn begin(destination: &Path) -> Result<(StagedDir, Vec<PathBuf>), AtomicError> {
        let parent = folder_of(destination);
        std::fs::create_dir_all(parent).map_err(AtomicError::new("creating folder", parent))?;
        let removed = remove_stale_siblings(destination)?;
        let staging = sibling(destination, "partial", std::process::id());
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(AtomicError::new("removing", &staging))?;
        }
        std::fs::create_dir(&staging).map_err(AtomicError::new("creating folder", &staging))?;
        Ok((
            StagedDir {
                destination: destination.to_path_buf(),
                staging,
                done: false,
            },
            removed,
        ))
    }

    /// The staging folder to write into.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The folder this stage will become.
    #[must_use]
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Puts the staged folder in place. An existing destination is moved
    /// aside first and deleted only once the new folder is in place; if the
    /// rename fails the old folder is put back. The caller decides
    /// beforehand whether an existing destination may be replaced.
    ///
    /// # Errors
    /// A rename or the removal of the old folder failed.
    pub fn commit(mut self) -> Result<(), AtomicError> {
        let old = sibling(&self.destination, "old", std::process::id());
        let had_old = self.destination.exists();
        if had_old {
            std::fs::rename(&self.destination, &old)
                .map_err(AtomicError::new("moving aside", &self.destination))?;
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.destination) {
            if had_old {
                // Put the old folder back rather than leave nothing.
                let _ = std::fs::rename(&old, &self.destination);
            }
            return Err(AtomicError::new("renaming into", &self.destination)(e));
        }
        self.done = true;
        sync_folder(folder_of(&self.destination))?;
        if had_old {
            std::fs::remove_dir_all(&old).map_err(AtomicError::new("removing", &old))?;
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Removes `.<name>.partial-<pid>` and `.<name>.old-<pid>` siblings of
/// `destination` whose process is gone; returns what it removed.
fn remove_stale_siblings(destination: &Path) -> Result<Vec<PathBuf>, AtomicError> {
    let parent = folder_of(destination);
    let name = file_name_of(destination);
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(parent) else {
        return Ok(removed);
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file_name.strip_prefix(&format!(".{name}.")) else {
            continue;
        };
        let pid = ["partial-", "old-"]
            .iter()
            .find_map(|tag| rest.strip_prefix(tag))
            .and_then(|pid| pid.parse::<u32>().ok());
        let Some(pid) = pid else { continue };
        if pid == std::process::id() || process_alive(pid) || !entry.path().is_dir() {
            continue;
        }
        let path = entry.path();
        std::fs::remove_dir_all(&path).map_err(AtomicError::new("removing", &path))?;
        removed.push(path);
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_stale_temporaries_of_the_file_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("participants.tsv");
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        let make = |name: &str, modified: std::time::SystemTime| {
            let f = File::create(dir.path().join(name)).unwrap();
            f.set_modified(modified).unwrap();
        };
        make(".participants.tsv.Ab3xYz.tmp", old); // killed mid-write: stale
        make(".participants.tsv.Qw8rTy.tmp", std::time::SystemTime::now()); // live
        make(".participants.tsv.notes.tmp", old); // not a name we make
        make(".other.tsv.Ab3xYz.tmp", old); // another file's
        make("participants.tsv.bak", old);
        let removed = remove_stale_temporaries(&path, std::time::Duration::from_secs(60)).unwrap();
        assert_eq!(removed, [dir.path().join(".participants.tsv.Ab3xYz.tmp")]);
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                ".other.tsv.Ab3xYz.tmp",
                ".participants.tsv.Qw8rTy.tmp",
                ".participants.tsv.notes.tmp",
                "participants.tsv.bak"
            ]
        );
        // A folder that does not exist yet holds nothing to remove.
        let nowhere = dir.path().join("no/such/file");
        assert!(
            remove_stale_temporaries(&nowhere, std::time::Duration::ZERO)
                .unwrap()
                .is_empty()
        );
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn several_files_appear_together_and_leave_no_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let paths = write_files(dir.path(), &[("a.txt", b"1"), ("b.txt", b"2")]).unwrap();
        assert_eq!(
            paths,
            vec![dir.path().join("a.txt"), dir.path().join("b.txt")]
        );
        assert_eq!(names(dir.path()), ["a.txt", "b.txt"]);
        write_file(&dir.path().join("a.txt"), b"3").unwrap();
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"3");
        assert_eq!(names(dir.path()), ["a.txt", "b.txt"]);
    }

    #[test]
    fn a_failed_file_leaves_the_old_ones_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        write_files(dir.path(), &[("a.txt", b"old")]).unwrap();
        // A name that cannot be a file in this folder makes the second write fail.
        let err =
            write_files(dir.path(), &[("a.txt", b"new"), ("no/such/b.txt", b"x")]).unwrap_err();
        assert!(err.to_string().contains("b.txt"), "{err}");
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"old");
        assert_eq!(names(dir.path()), ["a.txt"]);
    }

    thread_local! {
        /// The file name whose rename [`rename_into_place`] fails, on this
        /// test's thread only.
        static FAIL_RENAME_OF: std::cell::RefCell<Option<String>> =
            const { std::cell::RefCell::new(None) };
    }

    pub(super) fn rename_should_fail(path: &Path) -> bool {
        FAIL_RENAME_OF.with(|f| {
            f.borrow()
                .as_deref()
                .is_some_and(|name| path.file_name().is_some_and(|n| n == name))
        })
    }

    #[test]
    fn a_rename_failing_midway_puts_every_old_file_back() {
        let dir = tempfile::tempdir().unwrap();
        write_files(dir.path(), &[("a.txt", b"old a"), ("c.txt", b"old c")]).unwrap();
        FAIL_RENAME_OF.with(|f| *f.borrow_mut() = Some("c.txt".into()));
        // a.txt is replaced and b.txt created before c.txt's rename fails.
        let err = write_files(
            dir.path(),
            &[
                ("a.txt", b"new a"),
                ("b.txt", b"new b"),
                ("c.txt", b"new c"),
            ],
        )
        .unwrap_err();
        FAIL_RENAME_OF.with(|f| *f.borrow_mut() = None);
        assert!(err.to_string().contains("injected failure"), "{err}");
        assert!(err.to_string().contains("c.txt"), "{err}");
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"old a");
        assert_eq!(std::fs::read(dir.path().join("c.txt")).unwrap(), b"old c");
        assert_eq!(names(dir.path()), ["a.txt", "c.txt"]);
        // Without the failure the same call replaces all three.
        write_files(
            dir.path(),
            &[
                ("a.txt", b"new a"),
                ("b.txt", b"new b"),
                ("c.txt", b"new c"),
            ],
        )
        .unwrap();
        assert_eq!(names(dir.path()), ["a.txt", "b.txt", "c.txt"]);
        assert_eq!(std::fs::read(dir.path().join("c.txt")).unwrap(), b"new c");
    }

    #[test]
    fn a_folder_in_the_way_fails_the_write_and_keeps_the_old_files() {
        let dir = tempfile::tempdir().unwrap();
        write_files(dir.path(), &[("a.txt", b"old")]).unwrap();
        // A real rename failure: a file cannot replace a folder (EISDIR).
        std::fs::create_dir(dir.path().join("b.txt")).unwrap();
        std::fs::write(dir.path().join("b.txt/inside"), b"kept").unwrap();
        let err = write_files(dir.path(), &[("a.txt", b"new"), ("b.txt", b"x")]).unwrap_err();
        assert!(err.to_string().starts_with("renaming into"), "{err}");
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"old");
        assert_eq!(names(dir.path()), ["a.txt", "b.txt"]);
        assert_eq!(
            std::fs::read(dir.path().join("b.txt/inside")).unwrap(),
            b"kept"
        );
    }

    #[test]
    fn create_new_never_overwrites() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.json");
        create_new(&path, b"first").unwrap();
        let err = create_new(&path, b"second").unwrap_err();
        assert!(err.is_already_exists(), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), b"first");
        assert_eq!(names(dir.path()), ["s.json"]);
    }

    #[cfg(unix)]
    #[test]
    fn files_get_the_umask_mode_not_0600() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.txt");
        write_file(&path, b"x").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        // Whatever the umask, group or other read is kept unless it masks them;
        // the usual 022 gives 0644.
        assert_ne!(mode, 0o600, "mode {mode:o}");
        assert_eq!(mode & 0o600, 0o600);
    }

    #[test]
    fn the_error_names_the_os_error_once() {
        let dir = tempfile::tempdir().unwrap();
        // A plain file where a folder should be.
        std::fs::write(dir.path().join("plain"), b"").unwrap();
        let err = write_file(&dir.path().join("plain/x.txt"), b"x").unwrap_err();
        let text = format!("{:#}", anyhow_like(&err));
        assert_eq!(text.matches("os error").count(), 1, "{text}");
    }

    /// The message as an error chain prints it: each source after a colon.
    fn anyhow_like(e: &dyn std::error::Error) -> String {
        let mut text = e.to_string();
        let mut source = e.source();
        while let Some(s) = source {
            text = format!("{text}: {s}");
            source = s.source();
        }
        text
    }

    #[test]
    fn a_staged_folder_appears_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sets/default");
        {
            let (stage, _) = StagedDir::begin(&out).unwrap();
            std::fs::write(stage.path().join("a.png"), b"x").unwrap();
        }
        assert!(!out.exists());
        assert!(names(&dir.path().join("sets")).is_empty());
        let (stage, _) = StagedDir::begin(&out).unwrap();
        std::fs::write(stage.path().join("a.png"), b"one").unwrap();
        stage.commit().unwrap();
        let (stage, _) = StagedDir::begin(&out).unwrap();
        std::fs::write(stage.path().join("a.png"), b"two").unwrap();
        stage.commit().unwrap();
        assert_eq!(std::fs::read(out.join("a.png")).unwrap(), b"two");
        assert_eq!(names(&dir.path().join("sets")), ["default"]);
    }

    #[test]
    fn staging_left_by_a_dead_process_is_removed_and_reported() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("set");
        // A pid far above any pid_max Linux allows is never a live process.
        let stale = dir.path().join(".set.partial-4999999");
        std::fs::create_dir(&stale).unwrap();
        std::fs::write(stale.join("x.png"), b"x").unwrap();
        let foreign = dir.path().join(".set.partial-notapid");
        std::fs::create_dir(&foreign).unwrap();
        let (stage, removed) = StagedDir::begin(&out).unwrap();
        assert_eq!(removed, vec![stale.clone()]);
        assert!(!stale.exists());
        assert!(foreign.exists(), "only texsearch's own staging is removed");
        drop(stage);
    }
}
