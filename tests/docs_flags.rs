//! Every `--flag` README.md and docs/*.md mention for a texsearch
//! subcommand is one that subcommand's `--help` lists, so a flag renamed
//! or removed in the program, or misspelt in the docs, fails here.
//!
//! Which subcommand a flag belongs to:
//!
//! - on a command line (a line of a code block, or an inline code span)
//!   `texsearch SUB …` or `cargo run --release -- SUB …`: SUB (for
//!   `export bids`, that subcommand); other `cargo …` lines are cargo's,
//!   and `scripts/x.sh --flag` the script's;
//! - elsewhere (option tables, prose): the subcommands named in the nearest
//!   heading above that names one (`### \`texsearch generate\``); under a
//!   heading that names none, any subcommand; cargo's own flags
//!   (`--profile dev`) are not texsearch's to check.
//!
//! Code blocks are read when their first line is a command (examples,
//! usage synopses), not when they show output.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

mod docs_support;

use docs_support::documents;

/// The subcommands, as the words after `texsearch`.
const SUBCOMMANDS: &[&str] = &[
    "generate",
    "run",
    "pilot",
    "power",
    "analyze",
    "export bids",
    "emphasize",
    "serve",
];

/// Flags of cargo that the docs mention in prose, beside a cargo command.
const CARGO_FLAGS: &[&str] = &[
    "--profile",
    "--release",
    "--test",
    "--bench",
    "--nocapture",
    "--ignored",
    "--all-targets",
    "--no-deps",
    "--check",
];

/// The flags `texsearch SUB --help` lists, or `None` for a subcommand this
/// build does not have.
fn help_flags(sub: &str) -> Option<BTreeSet<String>> {
    let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(sub.split(' '))
        .arg("--help")
        .output()
        .unwrap();
    if !output.status.success() {
        return None;
    }
    Some(flags(&String::from_utf8_lossy(&output.stdout)))
}

/// The `--long-flag`s in `text`.
fn flags(text: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let mut rest = text;
    while let Some(at) = rest.find("--") {
        let before = rest[..at].chars().last();
        rest = &rest[at + 2..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-')
            .collect();
        let starts_word = before.is_none_or(|c| !(c.is_alphanumeric() || c == '-'));
        if starts_word && name.starts_with(|c: char| c.is_ascii_lowercase()) {
            found.insert(format!("--{}", name.trim_end_matches('-')));
        }
    }
    found
}

/// The subcommand a command line runs, the rest of the line after it; or
/// `Err(true)` for a line of another program (cargo), `Err(false)` for no
/// command at all.
fn command_of(line: &str) -> Result<(&'static str, &str), bool> {
    let line = line.trim().trim_start_matches("$ ");
    let rest = if let Some(r) = line.strip_prefix("cargo run --release --") {
        r
    } else if let Some(r) = line.strip_prefix("texsearch ") {
        r
    } else if line.starts_with("cargo ")
        || line
            .split_whitespace()
            .next()
            .is_some_and(|program| program.contains('/') && line.contains(' '))
    {
        // cargo, or a script such as `scripts/doc-figures.sh --timing`.
        return Err(true);
    } else {
        return Err(false);
    };
    let rest = rest.trim_start();
    for sub in SUBCOMMANDS {
        if let Some(after) = rest.strip_prefix(sub) {
            if after.is_empty() || after.starts_with(' ') {
                return Ok((sub, after));
            }
        }
    }
    Err(false)
}

/// One mention of a flag: document, line, flag, the subcommands it may
/// belong to (empty: any), whether on a command line of one.
type Mention = (String, usize, String, Vec<&'static str>, bool);

fn mentions(name: &str, text: &str) -> Vec<Mention> {
    let mut out = Vec::new();
    let mut section: Vec<&'static str> = Vec::new();
    let mut fenced = false;
    let mut commands = false;
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let line = *line;
        let trimmed = line.trim_start();
        if trimmed.starts_with("```") {
            fenced = !fenced;
            commands = fenced
                && lines[i + 1..]
                    .iter()
                    .find(|l| !l.trim().is_empty())
                    .is_some_and(|first| command_of(first) != Err(false));
            continue;
        }
        if fenced && !commands {
            continue;
        }
        if fenced {
            match command_of(line) {
                Ok((sub, rest)) => {
                    let rest = rest.split(" #").next().unwrap_or("");
                    for flag in flags(rest) {
                        out.push((name.to_string(), i + 1, flag, vec![sub], true));
                    }
                }
                Err(true) => {}
                // A usage synopsis continued on the next line, or output.
                Err(false) => {
                    for flag in flags(line) {
                        out.push((name.to_string(), i + 1, flag, section.clone(), false));
                    }
                }
            }
            continue;
        }
        if trimmed.starts_with('#') {
            let named: Vec<&'static str> = SUBCOMMANDS
                .iter()
                .copied()
                .filter(|sub| line.contains(&format!("`texsearch {sub}")))
                .collect();
            if !named.is_empty() {
                section = named;
            } else if trimmed.starts_with("# ") || trimmed.starts_with("## ") {
                section = Vec::new();
            }
            continue;
        }
        for (k, span) in line.split('`').enumerate() {
            if k % 2 == 0 {
                continue;
            }
            match command_of(span) {
                Ok((sub, rest)) => {
                    for flag in flags(rest) {
                        out.push((name.to_string(), i + 1, flag, vec![sub], true));
                    }
                }
                Err(true) => {}
                Err(false) => {
                    for flag in flags(span) {
                        out.push((name.to_string(), i + 1, flag, section.clone(), false));
                    }
                }
            }
        }
    }
    out
}

#[test]
fn every_flag_the_docs_mention_is_in_its_subcommands_help() {
    let helps: BTreeMap<&str, BTreeSet<String>> = SUBCOMMANDS
        .iter()
        .filter_map(|sub| help_flags(sub).map(|f| (*sub, f)))
        .collect();
    for sub in [
        "generate",
        "run",
        "pilot",
        "power",
        "analyze",
        "export bids",
    ] {
        assert!(helps.contains_key(sub), "texsearch {sub} --help failed");
    }
    let mut failures = Vec::new();
    let mut checked = 0;
    for (name, text) in documents() {
        for (doc, line, flag, subs, on_command_line) in mentions(&name, &text) {
            if flag == "--help" || flag == "--version" {
                continue;
            }
            if !on_command_line && CARGO_FLAGS.contains(&flag.as_str()) {
                continue;
            }
            let candidates: Vec<&str> = if subs.is_empty() {
                helps.keys().copied().collect()
            } else {
                subs.clone()
            };
            if candidates.iter().any(|sub| !helps.contains_key(sub)) {
                // A subcommand of another build (e.g. `serve`): not this one's to check.
                continue;
            }
            checked += 1;
            if !candidates.iter().any(|sub| helps[sub].contains(&flag)) {
                failures.push(format!(
                    "{doc}:{line}: {flag} is not in the --help of texsearch {}",
                    candidates.join(" / texsearch ")
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 40, "only {checked} flag mentions checked");
}

#[test]
fn mentions_are_assigned_to_their_subcommands() {
    let doc = "### `texsearch generate`\n\n| `--out DIR` | x |\n\n```sh\ntexsearch power --runs 10 # --not-this\ncargo test -- --nocapture\n```\n\nSee `texsearch export bids D O --include-practice`, `cargo bench --bench x`, `scripts/t.sh --x`.\n## Other\n\n`--anywhere`\n";
    let m = mentions("x.md", doc);
    let got: Vec<(usize, &str, Vec<&str>)> = m
        .iter()
        .map(|(_, l, f, s, _)| (*l, f.as_str(), s.clone()))
        .collect();
    assert_eq!(
        got,
        [
            (3, "--out", vec!["generate"]),
            (6, "--runs", vec!["power"]),
            (10, "--include-practice", vec!["export bids"]),
            (13, "--anywhere", vec![]),
        ]
    );
    assert_eq!(
        flags("a --x-y, b--no --z. -- --9"),
        BTreeSet::from(["--x-y".to_string(), "--z".to_string()])
    );
}
