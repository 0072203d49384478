//! Every command example in README.md and docs/*.md runs, so the docs cannot
//! drift from the program.
//!
//! The rules, which the docs follow:
//!
//! - A fenced block marked `sh` holds examples, one command a line (a
//!   trailing `# comment` is ignored). `texsearch ARGS` and
//!   `cargo run --release -- ARGS` run the built binary; the block's commands
//!   run in order, in a fresh copy of the repository's `experiments/` and
//!   `stimuli/` sources, with the default stimulus set generated, three
//!   simulated subjects' sessions in `experiments/texture-search/data/` and
//!   the stand-ins for a user's own files (`photo.png`, `my-layouts.toml`,
//!   …) from `tests/fixtures/doc-examples/`; each must exit 0.
//! - A block marked `<!-- example: fresh checkout -->` runs where a fresh
//!   checkout would: the sources and stand-ins only, no set, no data.
//! - A block that cannot run in a test (a real subject at a display, a
//!   photograph of the user's own, a benchmark) has the line
//!   `<!-- example: not run (REASON) -->` just before its fence.
//! - A fenced `text` block preceded by `<!-- example output -->` shows what
//!   the last command of the `sh` block before it prints: each of its
//!   non-blank lines must appear in the output, in order, where `[..]`
//!   stands for any text (times, paths, hashes).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One fenced block of a document.
#[derive(Debug)]
struct Block {
    doc: String,
    line: usize,
    info: String,
    marker: Option<String>,
    body: Vec<String>,
}

/// The fenced blocks of `text`, each with the HTML comment (if any) on the
/// last non-blank line before its fence.
fn blocks(doc: &str, text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut last_comment: Option<String> = None;
    let mut current: Option<Block> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if let Some(block) = current.as_mut() {
            if trimmed.starts_with("```") {
                out.push(current.take().unwrap());
            } else {
                block.body.push(line.to_string());
            }
            continue;
        }
        if let Some(info) = trimmed.strip_prefix("```") {
            current = Some(Block {
                doc: doc.to_string(),
                line: i + 1,
                info: info.trim().to_string(),
                marker: last_comment.take(),
                body: Vec::new(),
            });
        } else if trimmed.starts_with("<!--") {
            last_comment = Some(trimmed.to_string());
        } else if !trimmed.is_empty() {
            last_comment = None;
        }
    }
    out
}

/// The documents whose examples run.
fn documents() -> Vec<(String, String)> {
    let mut paths = vec![root().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    paths.extend(docs);
    paths
        .into_iter()
        .map(|p| {
            let name = p.strip_prefix(root()).unwrap().display().to_string();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}

/// The block's lines with `\`-continued lines joined.
fn joined_lines(body: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut continued = false;
    for line in body {
        let (text, continues) = match line.trim_end().strip_suffix('\\') {
            Some(t) => (t.to_string(), true),
            None => (line.clone(), false),
        };
        if continued {
            out.last_mut()
                .unwrap()
                .push_str(&format!(" {}", text.trim()));
        } else {
            out.push(text);
        }
        continued = continues;
    }
    out
}

/// The texsearch arguments of an example line, or `None` for a line that
/// is not a texsearch command.
fn texsearch_args(line: &str) -> Option<Vec<String>> {
    let command = line.split(" #").next().unwrap_or("").trim();
    let rest = command
        .strip_prefix("texsearch")
        .or_else(|| command.strip_prefix("cargo run --release --"))?;
    if !(rest.is_empty() || rest.starts_with(' ')) {
        return None;
    }
    Some(rest.split_whitespace().map(str::to_string).collect())
}

/// Runs the built binary in `dir`; panics with its output if it fails.
fn texsearch_in(dir: &Path, args: &[&str]) {
    let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "texsearch {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The sandbox every example block starts from, built once per test run:
/// the repository's experiment and layout sources, the generated default
/// stimulus set, session data of three simulated subjects in the default
/// experiment's data folder (as if they had been run), and the stand-ins
/// for a user's own files in `tests/fixtures/doc-examples/`.
fn template() -> &'static Path {
    static TEMPLATE: OnceLock<tempfile::TempDir> = OnceLock::new();
    TEMPLATE
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            copy_tree(fresh_template(), dir.path(), false);
            texsearch_in(dir.path(), &["generate"]);
            texsearch_in(dir.path(), &["pilot", "--subjects", "3"]);
            let data = dir.path().join("experiments/texture-search/data");
            std::fs::create_dir_all(&data).unwrap();
            for session in files_named(&dir.path().join("experiments/texture-search/pilot"), "sub-")
            {
                std::fs::copy(&session, data.join(session.file_name().unwrap())).unwrap();
            }
            std::fs::remove_dir_all(dir.path().join("experiments/texture-search/pilot")).unwrap();
            let _ = std::fs::remove_dir_all(dir.path().join("analysis"));
            dir
        })
        .path()
}

/// What a fresh checkout has: the experiment and layout sources and the
/// stand-ins for a user's own files, no generated set, no data.
fn fresh_template() -> &'static Path {
    static FRESH: OnceLock<tempfile::TempDir> = OnceLock::new();
    FRESH
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            for folder in ["experiments", "stimuli"] {
                for entry in std::fs::read_dir(root().join(folder)).unwrap() {
                    let entry = entry.unwrap();
                    if entry.file_type().unwrap().is_file() {
                        let to = dir.path().join(folder);
                        std::fs::create_dir_all(&to).unwrap();
                        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
                    }
                }
            }
            let stand_ins = root().join("tests/fixtures/doc-examples");
            if stand_ins.is_dir() {
                copy_tree(&stand_ins, dir.path(), false);
            }
            dir
        })
        .path()
}

/// Every file below `folder` whose name starts with `prefix`.
fn files_named(folder: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(folder).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.extend(files_named(&path, prefix));
        } else if path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
        {
            found.push(path);
        }
    }
    found
}

/// Copies `from` into `to`; with `link`, files are hard links (the
/// stimulus set is never written in place, only replaced whole).
fn copy_tree(from: &Path, to: &Path, link: bool) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target, link);
        } else if link {
            std::fs::hard_link(entry.path(), &target).unwrap();
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// A copy of [`template`] (or, `fresh`, of [`fresh_template`]) for one
/// example block.
fn sandbox(fresh: bool) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    copy_tree(
        if fresh { fresh_template() } else { template() },
        dir.path(),
        true,
    );
    dir
}

/// Whether `expected` (doc output, `[..]` wildcards) appears line by line,
/// in order, in `actual`; on failure, the first line not found.
fn find_in_order(expected: &[String], actual: &str) -> Result<(), String> {
    let mut lines = actual.lines();
    'expected: for want in expected.iter().filter(|l| !l.trim().is_empty()) {
        for got in lines.by_ref() {
            if wildcard_match(want.trim(), got.trim()) {
                continue 'expected;
            }
        }
        return Err(want.clone());
    }
    Ok(())
}

fn wildcard_match(pattern: &str, text: &str) -> bool {
    let parts: Vec<&str> = pattern.split("[..]").collect();
    if parts.len() == 1 {
        return pattern == text;
    }
    let mut rest = text;
    for (i, part) in parts.iter().enumerate() {
        if i == 0 {
            let Some(r) = rest.strip_prefix(part) else {
                return false;
            };
            rest = r;
        } else if i == parts.len() - 1 {
            return rest.ends_with(part);
        } else {
            let Some(at) = rest.find(part) else {
                return false;
            };
            rest = &rest[at + part.len()..];
        }
    }
    true
}

#[test]
#[ignore = "the docs are not yet marked up for executed examples; run with --ignored to see what fails"]
fn every_command_example_in_the_docs_runs_and_prints_what_the_docs_show() {
    let mut failures = Vec::new();
    let mut ran = 0;
    for (name, text) in documents() {
        let blocks = blocks(&name, &text);
        let mut last_output: Option<String> = None;
        for block in &blocks {
            let marker = block.marker.as_deref().unwrap_or("");
            if block.info == "text" && marker.starts_with("<!-- example output") {
                match &last_output {
                    Some(out) => {
                        if let Err(line) = find_in_order(&block.body, out) {
                            failures.push(format!(
                                "{}:{}: the output shown is not what the example prints; \
                                 first line not found: {line:?}\n--- printed ---\n{out}",
                                block.doc, block.line
                            ));
                        }
                    }
                    None => failures.push(format!(
                        "{}:{}: example output without an example before it",
                        block.doc, block.line
                    )),
                }
                continue;
            }
            if block.info != "sh" {
                continue;
            }
            last_output = None;
            if marker.starts_with("<!-- example: not run") {
                continue;
            }
            let dir = sandbox(marker.starts_with("<!-- example: fresh checkout"));
            for line in &joined_lines(&block.body) {
                if line.trim().is_empty() || line.trim_start().starts_with('#') {
                    continue;
                }
                let Some(args) = texsearch_args(line) else {
                    failures.push(format!(
                        "{}:{}: `{}` is not a texsearch command; mark the block \
                         `<!-- example: not run (reason) -->`",
                        block.doc,
                        block.line,
                        line.trim()
                    ));
                    continue;
                };
                let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
                    .args(&args)
                    .current_dir(dir.path())
                    .env("NO_COLOR", "1")
                    .output()
                    .unwrap();
                ran += 1;
                let printed = format!(
                    "{}{}",
                    String::from_utf8_lossy(&output.stdout),
                    String::from_utf8_lossy(&output.stderr)
                );
                if !output.status.success() {
                    failures.push(format!(
                        "{}:{}: `{}` failed ({}):\n{printed}",
                        block.doc,
                        block.line,
                        line.trim(),
                        output.status
                    ));
                }
                last_output = Some(printed);
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(
        ran >= 10,
        "only {ran} examples ran: the docs lost their examples?"
    );
}

#[test]
fn the_harness_reads_blocks_markers_and_wildcards() {
    let doc = "<!-- example: not run (a subject) -->\n```sh\ntexsearch run --subject 01\n```\n\n```sh\ncargo run --release -- pilot # main job\n```\n<!-- example output -->\n```text\nF(4, [..]) = [..]\n```\n";
    let b = blocks("x.md", doc);
    assert_eq!(b.len(), 3);
    assert_eq!(
        b[0].marker.as_deref(),
        Some("<!-- example: not run (a subject) -->")
    );
    assert_eq!(b[1].marker, None);
    assert_eq!(texsearch_args(&b[1].body[0]).unwrap(), ["pilot"]);
    assert_eq!(texsearch_args("scripts/test.sh"), None);
    assert_eq!(texsearch_args("texsearchx run"), None);
    assert!(find_in_order(&b[2].body, "table\nF(4, 371) = 2.63, p = .035\n").is_ok());
    assert!(find_in_order(&b[2].body, "F(3, 371) = 2.63\n").is_err());
    assert!(wildcard_match("a [..] c", "a bbb c"));
    assert!(!wildcard_match("a [..] c", "a bbb d"));
}
