//! One process per session: an exclusive OS lock (`flock`) on the
//! session's lock file, which the OS drops when its holder dies.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};

use super::{io_error, SessionError, SessionPaths};
use crate::provenance::utc_now;

/// The exclusive OS lock on a session's lock file, held while the session
/// runs; released when dropped (or when the process dies).
#[derive(Debug)]
pub struct SessionLock {
    _file: File,
    /// The pid a lock file named when it was taken over (its process was gone).
    pub took_over_pid: Option<u32>,
}

impl SessionLock {
    /// Takes the lock of the session whose files are `paths` (creating the
    /// data folder and the lock file), or says which process holds it.
    pub fn acquire(paths: &SessionPaths) -> Result<SessionLock, SessionError> {
        Self::take(paths, true)
    }

    /// Refuses, naming the holder, when another process holds the lock;
    /// takes it only for the check, leaves the lock file as it was and
    /// creates nothing (no lock file: nobody holds it).
    pub fn check(paths: &SessionPaths) -> Result<(), SessionError> {
        if !paths.lock.exists() {
            return Ok(());
        }
        Self::take(paths, false).map(drop)
    }

    fn take(paths: &SessionPaths, record: bool) -> Result<SessionLock, SessionError> {
        use fs4::fs_std::FileExt;
        let path = &paths.lock;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        let mut previous = String::new();
        if !file.try_lock_exclusive().map_err(|e| io_error(path, e))? {
            let _ = file.read_to_string(&mut previous);
            return Err(SessionError::Locked {
                path: path.clone(),
                holder: previous.trim().to_string(),
            });
        }
        let _ = file.read_to_string(&mut previous);
        if !record {
            return Ok(SessionLock {
                _file: file,
                took_over_pid: None,
            });
        }
        let took_over_pid = previous
            .split_whitespace()
            .find_map(|w| w.strip_prefix("pid="))
            .and_then(|p| p.parse::<u32>().ok())
            .filter(|&p| p != std::process::id());
        let holder = format!(
            "pid={} program={} started={}\n",
            std::process::id(),
            std::env::args()
                .next()
                .unwrap_or_default()
                .rsplit('/')
                .next()
                .unwrap_or(""),
            utc_now()
        );
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(drop))
            .and_then(|()| file.write_all(holder.as_bytes()))
            .and_then(|()| file.sync_data())
            .map_err(|e| io_error(path, e))?;
        Ok(SessionLock {
            _file: file,
            took_over_pid,
        })
    }
}
