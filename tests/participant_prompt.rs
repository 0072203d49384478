//! The participant fields asked at the terminal: `texsearch run` without
//! `--info`, its stdin a terminal (a pseudo-terminal from util-linux
//! `script`), on a virtual display (Xvfb + openbox, keys from xdotool).
//! The fields are asked once consent is given, while the window shows the
//! fields screen; each prompt names the levels, range and units it takes.
//! A value out of range and one not among the levels are refused with a
//! message naming what was expected and asked again; an optional field is
//! skipped with Enter; the values given end up in the session's sidecar.
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool) and
//! `script` (util-linux); never skipped.

mod present_support;

use std::io::{Read, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

use present_support::*;

const FIELDS: &str = "[consent]\ntext_file = \"consent.md\"\n\
    [participant]\nfields = [\n\
    { name = \"age\", kind = \"integer\", min = 18, max = 99, required = true, units = \"year\", description = \"Age in years\" },\n\
    { name = \"handedness\", kind = \"choice\", levels = [\"right\", \"left\"], required = true },\n\
    { name = \"note\", kind = \"text\" },\n\
    ]\n";

#[test]
fn the_terminal_prompt_refuses_bad_values_asks_again_and_stores_the_good_ones() {
    let mut display = Display::start(800, 600);
    let lab = Lab::new(2, FIELDS);
    std::fs::write(lab.dir.path().join("consent.md"), "Consent to take part.").unwrap();
    let command = format!(
        "{} run {} --subject 05",
        env!("CARGO_BIN_EXE_texsearch"),
        lab.experiment_path.display()
    );
    let mut child = Command::new("script")
        .args(["-q", "-e", "-c", &command, "/dev/null"])
        .env("DISPLAY", &display.name)
        .env("XDG_RUNTIME_DIR", display.runtime_dir.path())
        .env_remove("WAYLAND_DISPLAY")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("script (util-linux) runs");
    let mut keyboard = child.stdin.take().unwrap();
    let log = lab.file("05", 1, "_events.jsonl");
    // Consent comes first: nothing is asked, nothing personal stored.
    let (_, seen) = wait_event(&log, &mut child, 0, |e| onset(e, "consent", None));
    assert_eq!(sidecar(&lab, "05")["participant"], serde_json::json!({}));
    let (_, seen) = press_until(&mut display, "a", &log, &mut child, seen, |e| {
        onset(e, "participant_fields", None)
    });
    // The window waits for the terminal (and keeps presenting meanwhile).
    std::thread::sleep(Duration::from_millis(500));
    assert!(child.try_wait().unwrap().is_none(), "the run waits");
    assert_eq!(sidecar(&lab, "05")["participant"], serde_json::json!({}));
    // The experimenter's answers, typed into the terminal: an age out of
    // range, then a valid one; a hand that is not a level, then a level;
    // Enter for the optional note.
    keyboard.write_all(b"150\n23\nsideways\nleft\n\n").unwrap();
    keyboard.flush().unwrap();
    let (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "instructions", None));
    // Escape, then Q: the session ends as aborted, the values kept.
    let (_, seen) = press_until(&mut display, "Escape", &log, &mut child, seen, |e| {
        onset(e, "pause", None)
    });
    press_until(&mut display, "q", &log, &mut child, seen, |e| {
        e["event"] == "run_end"
    });
    wait_exit(&mut child);
    drop(keyboard);
    let status = child.wait().unwrap();
    let mut terminal = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut terminal)
        .unwrap();
    assert!(status.success(), "{terminal}");

    // What the terminal showed: each prompt, the refusals with what was
    // expected, and the prompt again after each refusal.
    let age_prompt = "age — Age in years [whole number from 18 to 99, year]: ";
    let hand_prompt = "handedness [one of right/left]: ";
    assert_eq!(terminal.matches(age_prompt).count(), 2, "{terminal}");
    assert_eq!(terminal.matches(hand_prompt).count(), 2, "{terminal}");
    assert_eq!(
        terminal
            .matches("note [text, at most 200 characters, Enter to skip]: ")
            .count(),
        1,
        "{terminal}"
    );
    let refused_age = terminal
        .find("\"150\": expected a whole number from 18 to 99")
        .unwrap_or_else(|| panic!("no refusal of 150: {terminal}"));
    assert!(terminal[refused_age..].contains(age_prompt), "{terminal}");
    let refused_hand = terminal
        .find("\"sideways\": expected one of right, left")
        .unwrap_or_else(|| panic!("no refusal of sideways: {terminal}"));
    assert!(refused_hand > refused_age);
    assert!(terminal[refused_hand..].contains(hand_prompt), "{terminal}");

    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lab.file("05", 1, ".json")).unwrap())
            .unwrap();
    assert_eq!(side["status"], "aborted");
    assert_eq!(
        side["participant"],
        serde_json::json!({ "age": 23, "handedness": "left" }),
        "{side:#}"
    );
}
