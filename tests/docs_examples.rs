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
//! - A block marked `<!-- example: fails -->` shows an error: each of its
//!   commands must exit with status 1 (a one-line error, not a panic).
//! - A fenced `text` block preceded by `<!-- example output -->` shows what
//!   the last command of the `sh` block before it prints: each of its
//!   non-blank lines must appear in the output, in order, where `[..]`
//!   stands for any text (times, paths, hashes).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod docs_support;

use docs_support::{documents, root};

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
fn every_command_example_in_the_docs_runs_and_prints_what_the_docs_show() {
    template();
    fresh_template();
    // The documents in parallel: each example block has a sandbox of its own.
    let results: Vec<(Vec<String>, usize)> = std::thread::scope(|scope| {
        let handles: Vec<_> = documents()
            .into_iter()
            .map(|(name, text)| scope.spawn(move || run_examples(&name, &text)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let ran: usize = results.iter().map(|r| r.1).sum();
    let failures: Vec<String> = results.into_iter().flat_map(|r| r.0).collect();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(
        ran >= 10,
        "only {ran} examples ran: the docs lost their examples?"
    );
}

/// Runs the example blocks of one document in order; the failures and the
/// number of commands run.
fn run_examples(name: &str, text: &str) -> (Vec<String>, usize) {
    let mut failures = Vec::new();
    let mut ran = 0;
    let blocks = blocks(name, text);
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
        let fails = marker.starts_with("<!-- example: fails");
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
            if fails && output.status.code() != Some(1) {
                failures.push(format!(
                    "{}:{}: `{}` should fail with exit status 1 ({}):\n{printed}",
                    block.doc,
                    block.line,
                    line.trim(),
                    output.status
                ));
            } else if !fails && !output.status.success() {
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
    (failures, ran)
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

/// One row of a power table as `texsearch power` prints it:
/// `subjects power mc_se significant/runs median_p size size_mc_se
/// significant/runs`.
#[derive(Debug, PartialEq)]
struct PowerRow {
    subjects: u32,
    power: f64,
    mc_se: f64,
    size: f64,
    size_mc_se: f64,
}

fn power_rows(printed: &str) -> Vec<PowerRow> {
    printed
        .lines()
        .filter_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() != 8 || !f[3].contains('/') || !f[7].contains('/') {
                return None;
            }
            Some(PowerRow {
                subjects: f[0].parse().ok()?,
                power: f[1].parse().ok()?,
                mc_se: f[2].parse().ok()?,
                size: f[5].parse().ok()?,
                size_mc_se: f[6].parse().ok()?,
            })
        })
        .collect()
}

/// The figures files of program output that `scripts/doc-figures.sh`
/// writes, those whose name starts with `prefix`: (name, the texsearch
/// arguments of the command on the first line, `$ texsearch …`, the rest).
fn figures_files(prefix: &str) -> Vec<(String, Vec<String>, String)> {
    let mut out = Vec::new();
    let mut paths: Vec<PathBuf> = std::fs::read_dir(root().join("docs/figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
        })
        .collect();
    paths.sort();
    for path in paths {
        let text = std::fs::read_to_string(&path).unwrap();
        let (first, rest) = text.split_once('\n').unwrap_or((&text, ""));
        // Measured figures (speed, timing) start with the machine instead.
        let Some(command) = first.strip_prefix("$ ") else {
            continue;
        };
        let args = texsearch_args(command)
            .unwrap_or_else(|| panic!("{}: no command on its first line", path.display()));
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        out.push((name, args, rest.to_string()));
    }
    out
}

fn run_in_sandbox(args: &[String]) -> String {
    let dir = sandbox(false);
    let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "texsearch {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The power figures the docs quote (docs/figures/power-*.txt, which the
/// docs' tables must equal: tests/docs_figures.rs) hold for the program as
/// it is, to three times the Monte-Carlo standard error they state.
#[test]
fn the_power_figures_hold_to_their_monte_carlo_error() {
    let files = figures_files("power-");
    assert!(files.len() >= 3, "power figures files: {}", files.len());
    for (name, args, text) in files {
        let quoted = power_rows(&text);
        assert!(!quoted.is_empty(), "{name}: no power table");
        let now = power_rows(&run_in_sandbox(&args));
        assert_eq!(
            now.iter().map(|r| r.subjects).collect::<Vec<_>>(),
            quoted.iter().map(|r| r.subjects).collect::<Vec<_>>(),
            "{name}: the subjects of the table"
        );
        for (q, n) in quoted.iter().zip(&now) {
            for (what, figure, se, now) in [
                ("power", q.power, q.mc_se, n.power),
                ("size", q.size, q.size_mc_se, n.size),
            ] {
                assert!(
                    (figure - now).abs() <= 3.0 * se.max(0.001),
                    "{name}: {} subjects: the figures file says {what} {figure} (MC SE {se}), \
                     `texsearch {}` now gives {now}: rerun scripts/doc-figures.sh and update the docs",
                    q.subjects,
                    args.join(" "),
                );
            }
        }
    }
}

/// The pilot tables in docs/figures/pilot-*.txt are what `texsearch pilot`
/// prints now, line for line (the pilot is seeded).
#[test]
fn the_pilot_figures_are_what_the_pilot_prints() {
    let files = figures_files("pilot-");
    assert!(!files.is_empty());
    for (name, args, text) in files {
        let expected: Vec<String> = text.lines().map(str::to_string).collect();
        let printed = run_in_sandbox(&args);
        if let Err(line) = find_in_order(&expected, &printed) {
            panic!(
                "{name}: `texsearch {}` no longer prints {line:?}: rerun \
                 scripts/doc-figures.sh and update the docs\n--- printed ---\n{printed}",
                args.join(" ")
            );
        }
    }
}

/// The screens docs/experiment.md lists for `screen_onset` are the ones the
/// program logs: every one of them appears in the simulated subjects' event
/// logs (all but `pause`, which needs an experimenter's Escape and is
/// checked through the window in tests/present_window.rs), and, as the doc
/// says, the end screen's onset follows `run_end`.
#[test]
fn the_screens_documented_for_screen_onset_are_the_ones_logged() {
    let doc = std::fs::read_to_string(root().join("docs/experiment.md")).unwrap();
    let doc = doc.split_whitespace().collect::<Vec<_>>().join(" ");
    let start = doc
        .find("`screen_onset` (`screen`: ")
        .expect("docs/experiment.md lists the screens of screen_onset");
    let list = &doc[start + "`screen_onset` (`screen`: ".len()..];
    let list = &list[..list.find("; `trial`)").unwrap()];
    let mut documented: Vec<String> = list
        .split(", ")
        .map(|item| item.split('`').nth(1).unwrap().to_string())
        .collect();
    documented.sort();

    let data = template().join("experiments/texture-search/data");
    let mut logged = std::collections::BTreeSet::from(["pause".to_string()]);
    let logs = files_named(&data, "sub-")
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with("_events.jsonl"))
        .collect::<Vec<_>>();
    assert_eq!(logs.len(), 3);
    for log in logs {
        let events: Vec<serde_json::Value> = std::fs::read_to_string(&log)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        for e in &events {
            if e["event"] == "screen_onset" {
                logged.insert(e["screen"].as_str().unwrap().to_string());
            }
        }
        let n = events.len();
        assert_eq!(events[n - 2]["event"], "run_end", "{}", log.display());
        assert_eq!(events[n - 1]["event"], "screen_onset", "{}", log.display());
        assert_eq!(events[n - 1]["screen"], "end", "{}", log.display());
    }
    assert_eq!(
        documented,
        logged.into_iter().collect::<Vec<_>>(),
        "docs/experiment.md's screen_onset screens against those logged"
    );
}

#[test]
fn power_rows_read_the_printed_table() {
    let printed = "subjects    power     MC SE  significant  median p    size     MC SE  significant\n      10    0.309     0.015     309/1000    0.1543   0.061     0.008      61/1000\n\n3000 simulated experiments in 2.2 s\n";
    assert_eq!(
        power_rows(printed),
        [PowerRow {
            subjects: 10,
            power: 0.309,
            mc_se: 0.015,
            size: 0.061,
            size_mc_se: 0.008,
        }]
    );
}

/// The decimal numbers (`3.04`, `0.589`) in `text`.
fn decimals(text: &str) -> Vec<String> {
    text.split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .map(|t| t.trim_matches('.'))
        .filter(|t| {
            t.split_once('.')
                .is_some_and(|(a, b)| !a.is_empty() && !b.is_empty() && !b.contains('.'))
        })
        .map(str::to_string)
        .collect()
}

/// Every figure the docs quote from a figures file is in it: the output
/// shown for a command whose figures file `scripts/doc-figures.sh` writes
/// (same command, same arguments) is a part of that file, line for line;
/// and every decimal number of a paragraph or table after
/// `<!-- figures: docs/figures/FILE -->` (up to the next blank line) is
/// one of FILE's numbers. So a figure edited in the docs alone, or
/// regenerated but not carried into the docs, fails here.
#[test]
fn the_docs_quote_the_figures_files() {
    let files: Vec<(String, Vec<String>, String)> = figures_files("");
    let mut checked = 0;
    let mut failures = Vec::new();
    for (name, text) in documents() {
        let blocks = blocks(&name, &text);
        for pair in blocks.windows(2) {
            let (command, shown) = (&pair[0], &pair[1]);
            if command.info != "sh"
                || !shown
                    .marker
                    .as_deref()
                    .is_some_and(|m| m.starts_with("<!-- example output"))
            {
                continue;
            }
            let Some(args) = joined_lines(&command.body)
                .iter()
                .rev()
                .find(|l| !l.trim().is_empty())
                .and_then(|l| texsearch_args(l))
            else {
                continue;
            };
            for (file, file_args, contents) in &files {
                if *file_args != args {
                    continue;
                }
                checked += 1;
                let fixed: Vec<String> = shown
                    .body
                    .iter()
                    .filter(|l| {
                        !l.contains("[..]")
                            && !l.starts_with("wrote ")
                            && !l.starts_with("sessions: ")
                            && !l.starts_with("report: ")
                    })
                    .cloned()
                    .collect();
                if let Err(line) = find_in_order(&fixed, contents) {
                    failures.push(format!(
                        "{name}:{}: shows {line:?}, which docs/figures/{file} does not have",
                        shown.line
                    ));
                }
            }
        }
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let Some(file) = line
                .trim()
                .strip_prefix("<!-- figures: docs/figures/")
                .and_then(|r| r.strip_suffix(" -->"))
            else {
                continue;
            };
            let contents = std::fs::read_to_string(root().join("docs/figures").join(file))
                .unwrap_or_else(|e| panic!("{name}:{}: docs/figures/{file}: {e}", i + 1));
            let known = decimals(&contents);
            let quoted: Vec<String> = lines[i + 1..]
                .iter()
                .take_while(|l| !l.trim().is_empty())
                .flat_map(|l| decimals(l))
                .collect();
            if quoted.is_empty() {
                failures.push(format!("{name}:{}: no figures after the marker", i + 1));
            }
            for number in quoted {
                checked += 1;
                if !known.contains(&number) {
                    failures.push(format!(
                        "{name}:{}: quotes {number}, which docs/figures/{file} does not have",
                        i + 1
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 8, "only {checked} quoted figures checked");
}

#[test]
fn decimals_are_the_numbers_with_a_point() {
    assert_eq!(
        decimals("| 21 | 0.589 | 3.04 s | 2026-12-15 | v1.2.3 | 12. |"),
        ["0.589", "3.04"]
    );
}
