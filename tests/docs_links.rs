//! Every relative link in README.md and docs/*.md resolves to a file that
//! exists and, where it names a heading (`file.md#heading`), to a heading
//! of that file (GitHub's anchor rules: lower case, punctuation dropped,
//! spaces to hyphens).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

mod docs_support;

use docs_support::root;

/// The markdown files whose links are checked.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![root().join("README.md"), root().join("analysis/README.md")];
    docs.extend(docs_support::docs_markdown());
    docs
}

/// Text outside fenced code blocks and inline code spans.
fn prose(markdown: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
            } else if !in_code {
                out.push(c);
            }
        }
        out.push('\n');
    }
    out
}

/// The targets of `[text](target)` links.
fn link_targets(markdown: &str) -> Vec<String> {
    let text = prose(markdown);
    let mut targets = Vec::new();
    let mut rest = text.as_str();
    while let Some(at) = rest.find("](") {
        rest = &rest[at + 2..];
        if let Some(end) = rest.find(')') {
            targets.push(rest[..end].trim().to_string());
            rest = &rest[end..];
        }
    }
    targets
}

/// GitHub's anchor of a heading line's text.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(markdown: &str) -> BTreeSet<String> {
    let mut fenced = false;
    let mut set = BTreeSet::new();
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced && line.starts_with('#') {
            set.insert(anchor(
                line.trim_start_matches('#').replace('`', "").as_str(),
            ));
        }
    }
    set
}

fn broken_links(doc: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(doc).unwrap();
    let folder = doc.parent().unwrap();
    let mut broken = Vec::new();
    for target in link_targets(&text) {
        if target.contains("://") || target.starts_with("mailto:") {
            continue;
        }
        let (file, heading) = match target.split_once('#') {
            Some((f, h)) => (f, Some(h)),
            None => (target.as_str(), None),
        };
        let path = if file.is_empty() {
            doc.to_path_buf()
        } else {
            folder.join(file)
        };
        if !path.exists() {
            broken.push(format!("{}: {target}: no such file", doc.display()));
            continue;
        }
        if let Some(h) = heading {
            let linked = std::fs::read_to_string(&path).unwrap_or_default();
            if !anchors(&linked).contains(h) {
                broken.push(format!("{}: {target}: no such heading", doc.display()));
            }
        }
    }
    broken
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let broken: Vec<String> = documents().iter().flat_map(|d| broken_links(d)).collect();
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_checker_sees_links_and_headings() {
    assert_eq!(
        link_targets("see [a](x.md#b-c) and `[no](code.md)`\n```\n[no](f.md)\n```\n"),
        ["x.md#b-c"]
    );
    assert_eq!(
        anchor(" `texsearch run` and more"),
        "texsearch-run-and-more"
    );
    assert_eq!(anchor("Reproducing Su (2005)"), "reproducing-su-2005");
    let dir = tempfile::tempdir().unwrap();
    let doc = dir.path().join("a.md");
    std::fs::write(
        &doc,
        "# Top\n[x](a.md#top) [y](a.md#gone) [z](missing.md)\n",
    )
    .unwrap();
    assert_eq!(broken_links(&doc).len(), 2);
}

/// Every text file below `folder` (sources, docs, scripts, experiment
/// files), skipping build output and dependencies.
fn text_files(folder: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(folder).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if path.is_dir() {
            if !matches!(
                name.as_str(),
                "target" | "tools" | "sets" | "data" | "pilot"
            ) && !name.starts_with('.')
            {
                text_files(&path, out);
            }
        } else if ["rs", "md", "toml", "sh", "py", "R", "html", "js"]
            .iter()
            .any(|ext| name.ends_with(&format!(".{ext}")))
        {
            out.push(path);
        }
    }
}

/// Nothing cites a design document by the upper-case name `DESIGN` + `.md`:
/// the repository's design document is docs/design.md, and a citation of
/// the other name points nowhere.
#[test]
fn nothing_cites_a_design_document_the_repository_does_not_have() {
    let wrong = ["DESIGN", ".md"].concat();
    let mut files = Vec::new();
    text_files(&root(), &mut files);
    assert!(files.len() > 50, "only {} files searched", files.len());
    let citing: Vec<String> = files
        .iter()
        .filter(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(&wrong)))
        .map(|p| p.strip_prefix(root()).unwrap().display().to_string())
        .collect();
    assert!(citing.is_empty(), "cite {wrong}: {citing:?}");
    assert!(root().join("docs/design.md").is_file());
}
