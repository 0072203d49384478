//! Reading the expected-value CSVs that the committed R scripts write
//! under `tests/fixtures/`, and comparing against them.

use std::collections::HashMap;
use std::path::Path;

/// Relative tolerance of the comparisons against R.
pub const TOLERANCE: f64 = 1e-8;

/// The rows of the CSV at `path` as maps from column to (trimmed) value.
pub fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .map(String::from)
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

/// `row[key]` as a number.
pub fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?}", row[key]))
}

/// `got` agrees with R's `want` to [`TOLERANCE`] relative.
pub fn assert_close(what: &str, got: f64, want: f64) {
    let scale = got.abs().max(want.abs());
    assert!(
        (got - want).abs() <= TOLERANCE * scale,
        "{what}: got {got:e}, R says {want:e} (relative difference {:e})",
        (got - want).abs() / scale
    );
}
