//! What a resume does to files a crash left behind: a torn or garbage last
//! line, or cursor members past the last recorded trial, moved into a side
//! file `<file>.torn-<k>` (never dropped); and the check of the recorded
//! trials against the schedule.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::format::{complete_len, cursor_members, CsvLines, CursorMember, ScheduleEntry, COLUMNS};
use super::writer::sync_dir;
use super::{io_error, SessionError};

/// Moves `bytes[keep..]` of `path` into a new side file `<path>.torn-<k>`
/// (fsync'ed) and truncates `path` to `keep` bytes. Returns the side file.
fn move_tail_aside(
    path: &Path,
    file: &mut File,
    bytes: &[u8],
    keep: usize,
) -> Result<PathBuf, SessionError> {
    let (side, mut side_file) = (1..)
        .map(|k| PathBuf::from(format!("{}.torn-{k}", path.display())))
        .find_map(
            |side| match OpenOptions::new().write(true).create_new(true).open(&side) {
                Ok(f) => Some(Ok((side, f))),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => None,
                Err(e) => Some(Err(io_error(&side, e))),
            },
        )
        .expect("some side-file name is free")?;
    side_file
        .write_all(&bytes[keep..])
        .and_then(|()| side_file.sync_all())
        .map_err(|e| io_error(&side, e))?;
    sync_dir(&side)?;
    file.set_len(keep as u64)
        .and_then(|()| file.seek(SeekFrom::End(0)).map(drop))
        .and_then(|()| file.sync_all())
        .map_err(|e| io_error(path, e))?;
    Ok(side)
}

fn read_for_repair(path: &Path) -> Result<(File, Vec<u8>), SessionError> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| io_error(path, e))?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)
        .map_err(|e| io_error(path, e))?;
    Ok((file, bytes))
}

/// If `path` does not end with a newline, moves the bytes after its last
/// newline (a torn line, [`complete_len`]) into a new side file
/// `<path>.torn-<k>` (fsync'ed) and truncates `path` to its last complete
/// line. Returns the side file, if any.
pub fn repair_torn_line(path: &Path) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    let keep = complete_len(&bytes);
    if keep == bytes.len() {
        return Ok(None);
    }
    move_tail_aside(path, &mut file, &bytes, keep).map(Some)
}

/// For the event log: if its last line is not a JSON object (garbage
/// written by a dying process or a disk error), moves it into a side file
/// like a torn line. Call after [`repair_torn_line`].
pub fn repair_garbage_line(path: &Path) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    let body = bytes.strip_suffix(b"\n").unwrap_or(&bytes);
    if body.is_empty() {
        return Ok(None);
    }
    let start = body.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let parses =
        serde_json::from_slice::<serde_json::Map<String, serde_json::Value>>(&body[start..])
            .is_ok();
    if parses {
        return Ok(None);
    }
    move_tail_aside(path, &mut file, &bytes, start).map(Some)
}

/// Cuts the cursor file back to its complete gzip members that belong to
/// trials `1..=recorded` (plus the header member), moving the rest (a torn
/// member, or the path of a trial whose CSV row never reached the disk)
/// into a side file. Returns the side file, if any.
pub fn repair_cursor_file(path: &Path, recorded: usize) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    let mut keep = 0;
    for (text, end) in cursor_members(&bytes) {
        let belongs = match CursorMember::of(&text) {
            CursorMember::Header => true,
            CursorMember::Trial(t) => t <= recorded,
            CursorMember::Unknown => false,
        };
        if !belongs {
            break;
        }
        keep = end;
    }
    if keep == bytes.len() {
        return Ok(None);
    }
    move_tail_aside(path, &mut file, &bytes, keep).map(Some)
}

/// The trials recorded in a session CSV (its complete lines, [`CsvLines`];
/// a resume repairs a torn line first), checked against the schedule:
/// rows must be trials 1, 2, ... in order with the scheduled layout and
/// condition. Returns how many there are.
pub(super) fn recorded_trials(
    path: &Path,
    schedule: &[ScheduleEntry],
) -> Result<usize, SessionError> {
    let mut csv = CsvLines::open(path).map_err(|e| io_error(path, e))?;
    let reader = csv.reader();
    let parse_error = |line: usize, message: String| SessionError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let header = reader
        .headers()
        .map_err(|e| parse_error(1, e.to_string()))?
        .clone();
    if header.iter().ne(COLUMNS) {
        return Err(parse_error(
            1,
            format!(
                "header {:?}, expected {}",
                header.iter().collect::<Vec<_>>(),
                COLUMNS.join(",")
            ),
        ));
    }
    let mut n = 0;
    for (i, row) in reader.records().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| parse_error(line, e.to_string()))?;
        let Some(expected) = schedule.get(n) else {
            return Err(parse_error(
                line,
                format!("more rows than the {} scheduled trials", schedule.len()),
            ));
        };
        let (trial, layout, condition) = (&row[3], &row[4], &row[5]);
        if trial != expected.trial.to_string()
            || layout != expected.layout
            || condition != expected.condition.name()
        {
            return Err(parse_error(
                line,
                format!(
                    "trial {trial} layout {layout} condition {condition}, but the schedule has trial {} layout {} condition {}",
                    expected.trial, expected.layout, expected.condition
                ),
            ));
        }
        n += 1;
    }
    Ok(n)
}
