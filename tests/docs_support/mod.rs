//! What the docs tests share: the repository root and the documents they
//! read.

use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// docs/*.md, sorted.
pub fn docs_markdown() -> Vec<PathBuf> {
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    docs
}

/// README.md and docs/*.md, each as (path from the root, text).
#[allow(dead_code)] // not every test file that includes this module reads them
pub fn documents() -> Vec<(String, String)> {
    std::iter::once(root().join("README.md"))
        .chain(docs_markdown())
        .map(|p| {
            let name = p.strip_prefix(root()).unwrap().display().to_string();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}
