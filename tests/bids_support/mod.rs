//! The official BIDS validator (`scripts/setup.d/bids-validator.sh`), run on
//! an exported dataset, for the tests of `texsearch export bids`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// Where the setup script installs the validator.
pub fn validator() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tools/bids-validator/node_modules/.bin/bids-validator")
}

/// Runs the official validator; returns (errors, warnings) as (code, reason).
pub fn validate(dir: &Path) -> (Vec<String>, Vec<String>) {
    let bin = validator();
    assert!(
        bin.exists(),
        "the BIDS validator is not installed at {}: run scripts/setup.d/bids-validator.sh (the README's test command runs every scripts/setup.d/*.sh before cargo test)",
        bin.display()
    );
    let output = Command::new(&bin).arg(dir).arg("--json").output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "validator output is not JSON ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    let list = |kind: &str| -> Vec<String> {
        report["issues"][kind]
            .as_array()
            .unwrap_or_else(|| panic!("no issues.{kind} in {report}"))
            .iter()
            .map(|i| {
                let files: Vec<String> = i["files"]
                    .as_array()
                    .map(|fs| {
                        fs.iter()
                            .map(|f| {
                                format!(
                                    "{} {}",
                                    f["file"]["relativePath"].as_str().unwrap_or(""),
                                    f["evidence"].as_str().unwrap_or("")
                                )
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                format!("{} {}: {}", i["key"], i["reason"], files.join("; "))
            })
            .collect()
    };
    (list("errors"), list("warnings"))
}
