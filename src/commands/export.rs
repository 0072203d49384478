//! `texsearch export bids`: a session data folder as a BIDS dataset.

use std::path::Path;

use super::CommandError;
use crate::experiment::bids::{export_bids, ExportOptions, ExportSummary};

/// Writes the BIDS dataset `out` from the sessions in `data`.
///
/// # Errors
/// [`CommandError::Export`] naming both folders.
pub fn bids(data: &Path, out: &Path, options: &ExportOptions) -> Result<Exported, CommandError> {
    export_bids(data, out, options)
        .map(Exported)
        .map_err(|source| CommandError::Export {
            data: data.to_path_buf(),
            out: out.to_path_buf(),
            source,
        })
}

/// What the export wrote; printed by [`std::fmt::Display`].
#[derive(Debug, Clone, PartialEq)]
pub struct Exported(pub ExportSummary);

impl std::fmt::Display for Exported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.0;
        writeln!(
            f,
            "wrote {}: {} subjects, {} sessions, {} trials",
            s.out.display(),
            s.subjects,
            s.sessions,
            s.trials
        )?;
        if s.declined > 0 {
            writeln!(f, "{} declined sessions left out", s.declined)?;
        }
        Ok(())
    }
}
