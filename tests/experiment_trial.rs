//! Every path through the trial state machine, driven with synthetic events.

mod experiment_support;

use experiment_support::{geometry, shows, target};
use texsearch::condition::Condition;
use texsearch::experiment::definition::{
    CalibrationSettings, DisplaySettings, ResponsePolicy, Scaling, TrialSettings,
};
use texsearch::experiment::trial::*;

const MS: u64 = 1_000_000;

fn trials(n: usize) -> Vec<PlannedTrial> {
    (0..n)
        .map(|i| PlannedTrial {
            trial: i + 1,
            practice: false,
            layout: format!("L{:02}", i + 1),
            condition: Condition::THESIS[i % 5],
            image: format!("L{:02}_{}.png", i + 1, Condition::THESIS[i % 5]),
            target: target(i),
        })
        .collect()
}

fn settings(response: ResponsePolicy) -> TrialSettings {
    TrialSettings {
        timeout_s: 5.0,
        response,
        hit_margin_px: 2.0,
    }
}

fn machine(response: ResponsePolicy, n: usize) -> TrialMachine {
    let calibration = CalibrationSettings {
        dot_radius_px: 5.0,
        click_tolerance_px: 10.0,
        warp_cursor: true,
    };
    TrialMachine::new(calibration, settings(response), geometry(), trials(n), 0)
}

fn records(actions: &[Action]) -> Vec<TrialRecord> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Record(r) => Some((**r).clone()),
            _ => None,
        })
        .collect()
}

fn click_kinds(actions: &[Action]) -> Vec<ClickKind> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Log(LogEntry::Click { kind, .. }) => Some(*kind),
            _ => None,
        })
        .collect()
}

fn click(m: &mut TrialMachine, x_px: f64, y_px: f64, t_ms: u64) -> Vec<Action> {
    m.handle(Event::MouseClicked {
        x_px,
        y_px,
        t_ns: t_ms * MS,
    })
}

fn frame(m: &mut TrialMachine, t_ms: u64) -> Vec<Action> {
    m.handle(Event::FramePresented { t_ns: t_ms * MS })
}

fn key(m: &mut TrialMachine, key: Key, t_ms: u64) -> Vec<Action> {
    m.handle(Event::KeyPressed {
        key,
        t_ns: t_ms * MS,
    })
}

/// Screen position of the centre of trial `i`'s target (0-based).
fn on_target(i: usize) -> (f64, f64) {
    experiment_support::screen_centre_of(&target(i))
}

/// Starts `m` and passes the instructions and trial 1's calibration, so the
/// stimulus of trial 1 is up with its onset at 1000 ms.
fn to_first_stimulus(m: &mut TrialMachine) {
    assert_eq!(shows(&m.start()), vec![Screen::Instructions]);
    frame(m, 0);
    let a = click(m, 3.0, 3.0, 500);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 1 }]);
    frame(m, 600);
    let a = click(m, 100.0, 50.0, 900);
    assert_eq!(
        shows(&a),
        vec![Screen::Stimulus {
            trial: 1,
            image: "L01_Original.png".into()
        }]
    );
    let a = frame(m, 1000);
    assert!(matches!(
        a.as_slice(),
        [Action::Log(LogEntry::ScreenOnset {
            screen: Screen::Stimulus { trial: 1, .. },
            t_ns: 1_000_000_000
        })]
    ));
}

#[test]
fn instructions_then_calibration_warps_the_cursor_to_the_centre() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    m.start();
    let a = key(&mut m, Key::Continue, 10);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 1 }]);
    assert!(a.contains(&Action::WarpCursor {
        x_px: 100.0,
        y_px: 50.0
    }));
}

#[test]
fn calibration_clicks_off_the_dot_or_before_onset_do_not_advance() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    m.start();
    click(&mut m, 3.0, 3.0, 100);
    // Before the calibration screen's first frame: ignored.
    let a = click(&mut m, 100.0, 50.0, 150);
    assert!(shows(&a).is_empty());
    assert_eq!(click_kinds(&a), vec![ClickKind::Early]);
    frame(&mut m, 200);
    // 10.5 px from the centre, tolerance 10: a miss.
    let a = click(&mut m, 110.5, 50.0, 300);
    assert!(shows(&a).is_empty());
    assert_eq!(click_kinds(&a), vec![ClickKind::CalibrationMiss]);
    let a = click(&mut m, 100.0, 59.5, 700);
    assert_eq!(click_kinds(&a), vec![ClickKind::CalibrationHit]);
    assert!(matches!(
        shows(&a).as_slice(),
        [Screen::Stimulus { trial: 1, .. }]
    ));
    frame(&mut m, 800);
    let (x, y) = on_target(0);
    let r = records(&click(&mut m, x, y, 1800));
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].calibration_misses, 1);
    assert!(
        (r[0].calibration_rt_s - 0.5).abs() < 1e-9,
        "{}",
        r[0].calibration_rt_s
    );
}

#[test]
fn a_hit_records_rt_from_onset_and_the_click_in_stimulus_pixels() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    let (x, y) = on_target(0);
    let a = click(&mut m, x, y, 3250);
    let r = records(&a);
    assert_eq!(r.len(), 1);
    let r = &r[0];
    assert_eq!(r.outcome, Outcome::Hit);
    assert!(r.hit());
    assert!((r.rt_s.unwrap() - 2.25).abs() < 1e-9);
    assert!((r.onset_s - 1.0).abs() < 1e-12);
    // Target 0 spans x 5..15, y 5..15 in stimulus pixels: its centre.
    assert_eq!((r.click_x_px, r.click_y_px), (Some(10.0), Some(10.0)));
    assert_eq!(r.misclicks, 0);
    assert_eq!(
        (r.layout.as_str(), r.condition),
        ("L01", Condition::ORIGINAL)
    );
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 2 }]);
}

#[test]
fn misclicks_are_counted_and_the_trial_goes_on_until_the_target_is_hit() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    // Stimulus (40, 40) is far from target 0; and a click off the image.
    let a = click(&mut m, 68.0 + 40.0, 26.0 + 40.0, 1500);
    assert!(records(&a).is_empty() && shows(&a).is_empty());
    assert_eq!(click_kinds(&a), vec![ClickKind::Misclick]);
    assert!(records(&click(&mut m, 5.0, 5.0, 1600)).is_empty());
    // 1.5 px right of the target's edge (x = 15) is within the 2 px margin.
    let r = records(&click(&mut m, 68.0 + 16.5, 26.0 + 10.0, 2000));
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].misclicks, 2);
    assert_eq!(r[0].outcome, Outcome::Hit);
    assert_eq!(r[0].click_x_px, Some(16.5));
}

#[test]
fn first_click_policy_ends_the_trial_on_a_miss() {
    let mut m = machine(ResponsePolicy::FirstClick, 2);
    to_first_stimulus(&mut m);
    let a = click(&mut m, 68.0 + 40.0, 26.0 + 40.0, 1400);
    let r = records(&a);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].outcome, Outcome::Miss);
    assert!(!r[0].hit());
    assert!((r[0].rt_s.unwrap() - 0.4).abs() < 1e-9);
    assert_eq!(r[0].misclicks, 0);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 2 }]);
}

#[test]
fn a_timeout_ends_the_trial_with_no_hit_and_no_rt() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    assert_eq!(m.deadline_ns(), Some(6_000 * MS));
    assert!(records(&m.handle(Event::Tick { t_ns: 5_999 * MS })).is_empty());
    let a = m.handle(Event::Tick { t_ns: 6_000 * MS });
    let r = records(&a);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].outcome, Outcome::Timeout);
    assert_eq!((r[0].rt_s, r[0].click_x_px), (None, None));
    assert!((r[0].offset_s - 6.0).abs() < 1e-12);
    assert!(a
        .iter()
        .any(|a| matches!(a, Action::Log(LogEntry::Timeout { trial: 1, .. }))));
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 2 }]);
}

#[test]
fn a_click_on_the_target_after_the_deadline_is_a_timeout_not_a_hit() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    let (x, y) = on_target(0);
    let a = click(&mut m, x, y, 7_000);
    let r = records(&a);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].outcome, Outcome::Timeout);
    // The click came before the calibration screen was presented: ignored.
    assert_eq!(click_kinds(&a), vec![ClickKind::Early]);
}

#[test]
fn a_frame_after_the_deadline_is_not_taken_for_the_calibration_onset() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    // The presenter only learns of the timeout from this frame, which was
    // drawn with the stimulus still up.
    let a = frame(&mut m, 6_010);
    assert_eq!(records(&a).len(), 1);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 2 }]);
    assert!(!a
        .iter()
        .any(|a| matches!(a, Action::Log(LogEntry::ScreenOnset { .. }))));
    assert_eq!(
        click_kinds(&click(&mut m, 100.0, 50.0, 6_012)),
        vec![ClickKind::Early]
    );
    frame(&mut m, 6_027);
    let a = click(&mut m, 100.0, 50.0, 6_327);
    assert_eq!(click_kinds(&a), vec![ClickKind::CalibrationHit]);
}

#[test]
fn escape_pauses_and_resume_restarts_the_interrupted_trial_at_calibration() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    let a = key(&mut m, Key::Escape, 1500);
    assert_eq!(shows(&a), vec![Screen::Pause]);
    assert!(a.iter().any(|a| matches!(
        a,
        Action::Log(LogEntry::Pause {
            interrupted_trial: Some(1),
            ..
        })
    )));
    assert_eq!(m.deadline_ns(), None, "no timeout while paused");
    frame(&mut m, 1520);
    // Clicks during the pause change nothing.
    let (x, y) = on_target(0);
    assert!(records(&click(&mut m, x, y, 1600)).is_empty());
    assert!(records(&m.handle(Event::Tick { t_ns: 60_000 * MS })).is_empty());
    let a = key(&mut m, Key::Continue, 61_000);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 1 }]);
    frame(&mut m, 61_100);
    click(&mut m, 100.0, 50.0, 61_500);
    frame(&mut m, 62_000);
    let r = records(&click(&mut m, x, y, 62_800));
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].trial, 1);
    assert!(
        (r[0].rt_s.unwrap() - 0.8).abs() < 1e-9,
        "onset is the new presentation"
    );
}

#[test]
fn escape_on_the_instructions_returns_to_them() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    m.start();
    assert_eq!(shows(&key(&mut m, Key::Escape, 5)), vec![Screen::Pause]);
    let a = key(&mut m, Key::Continue, 10);
    assert_eq!(shows(&a), vec![Screen::Instructions]);
}

#[test]
fn quit_from_the_pause_aborts_the_session() {
    let mut m = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut m);
    key(&mut m, Key::Escape, 1500);
    // Quit is only honoured from the pause; Q elsewhere is just logged.
    let a = key(&mut m, Key::Quit, 1600);
    assert_eq!(shows(&a), vec![Screen::End]);
    assert!(a.contains(&Action::Finish(SessionStatus::Aborted)));
    assert!(records(&a).is_empty());
    assert!(m.is_finished());
    let mut other = machine(ResponsePolicy::UntilHit, 2);
    to_first_stimulus(&mut other);
    assert!(shows(&key(&mut other, Key::Quit, 1500)).is_empty());
    assert!(!other.is_finished());
}

#[test]
fn the_last_trial_ends_the_session_complete() {
    let mut m = machine(ResponsePolicy::UntilHit, 1);
    to_first_stimulus(&mut m);
    let (x, y) = on_target(0);
    let a = click(&mut m, x, y, 2000);
    assert_eq!(records(&a).len(), 1);
    assert_eq!(shows(&a), vec![Screen::End]);
    assert_eq!(a.last(), Some(&Action::Finish(SessionStatus::Complete)));
    // Nothing more happens after the end.
    assert!(records(&click(&mut m, x, y, 3000)).is_empty());
}

#[test]
fn a_resumed_machine_starts_at_its_first_unfinished_trial() {
    let calibration = CalibrationSettings::default();
    let mut m = TrialMachine::new(
        calibration.clone(),
        settings(ResponsePolicy::UntilHit),
        geometry(),
        trials(3),
        2,
    );
    assert_eq!(shows(&m.start()), vec![Screen::Instructions]);
    let a = click(&mut m, 1.0, 1.0, 10);
    assert_eq!(shows(&a), vec![Screen::Calibration { trial: 3 }]);
    let mut done = TrialMachine::new(
        calibration,
        settings(ResponsePolicy::UntilHit),
        geometry(),
        trials(3),
        3,
    );
    assert!(done
        .start()
        .contains(&Action::Finish(SessionStatus::Complete)));
}

#[test]
fn dropped_frames_count_missed_refreshes_while_the_stimulus_is_up() {
    let mut m = machine(ResponsePolicy::UntilHit, 1);
    to_first_stimulus(&mut m);
    // Onset at 1000 ms, then 60 Hz frames with one 50 ms gap (2 missed refreshes).
    let mut t_ns = 1_000 * MS;
    for interval_ns in [16_666_667, 16_666_667, 50_000_000, 16_666_667] {
        t_ns += interval_ns;
        m.handle(Event::FramePresented { t_ns });
    }
    let (x, y) = on_target(0);
    let r = &records(&click(&mut m, x, y, 2000))[0];
    assert_eq!(r.frames, 5);
    assert_eq!(r.dropped_frames, 2);
    assert!((r.max_frame_interval_s.unwrap() - 0.05).abs() < 1e-9);
}

#[test]
fn clicks_map_through_a_scaled_stimulus_rectangle() {
    let display = DisplaySettings {
        background_grey: 128,
        scaling: Scaling::Fit,
    };
    // A 1024×768 stimulus on a 800×600 screen: scaled by 0.78125, no offset.
    let rect = Rect::for_stimulus(&display, 800, 600, 1024, 768).unwrap();
    assert_eq!((rect.x_px, rect.y_px), (0.0, 0.0));
    assert!((rect.width_px - 800.0).abs() < 1e-9 && (rect.height_px - 600.0).abs() < 1e-9);
    let g = Geometry {
        screen_width_px: 800.0,
        screen_height_px: 600.0,
        stimulus_rect: rect,
        stimulus_width_px: 1024.0,
        stimulus_height_px: 768.0,
        refresh_hz: 60.0,
    };
    let (x, y) = g.to_stimulus(400.0, 300.0);
    assert!((x - 512.0).abs() < 1e-9 && (y - 384.0).abs() < 1e-9);
    // Native on a larger screen: centred on whole pixels.
    let native = DisplaySettings::default();
    let rect = Rect::for_stimulus(&native, 1921, 1080, 1024, 768).unwrap();
    assert_eq!(
        (rect.x_px, rect.y_px, rect.width_px),
        (448.0, 156.0, 1024.0)
    );
    // Native on a smaller screen is refused.
    assert!(Rect::for_stimulus(&native, 800, 600, 1024, 768).is_err());
}

/// Every screen of a session with every optional page, with the machine as
/// it stands when that screen is up and drawn.
fn every_screen_of_a_full_session() -> Vec<(Screen, TrialMachine, u64)> {
    use texsearch::experiment::definition::PreviewShow;
    use texsearch::experiment::flow::FlowPlan;
    let mut planned = trials(4);
    planned[0].practice = true;
    let flow = FlowPlan {
        consent_paragraphs: 3,
        participant_fields: true,
        preview: PreviewShow::EveryTrial,
        feedback: true,
        break_every_trials: 2,
        break_min_ns: 1_000 * MS,
        ..FlowPlan::default()
    };
    let mut m = TrialMachine::new(
        CalibrationSettings {
            dot_radius_px: 5.0,
            click_tolerance_px: 10.0,
            warp_cursor: false,
        },
        settings(ResponsePolicy::UntilHit),
        geometry(),
        planned.clone(),
        0,
    )
    .with_flow(flow, true);
    let (cx, cy) = geometry().centre();
    let mut seen = Vec::new();
    let mut t_ms = 0;
    let mut screen = shows(&m.start()).pop().unwrap();
    let mut paused = false;
    while screen != Screen::End {
        t_ms += 2_000;
        frame(&mut m, t_ms);
        seen.push((screen.clone(), m.clone(), t_ms * MS));
        t_ms += 2_000;
        let out = match &screen {
            Screen::Consent { paragraph } if *paragraph < 2 => key(&mut m, Key::ScrollDown, t_ms),
            Screen::Consent { .. } => key(&mut m, Key::Agree, t_ms),
            // One pause, from the first stimulus.
            Screen::Stimulus { .. } if !paused => {
                paused = true;
                key(&mut m, Key::Escape, t_ms)
            }
            Screen::Stimulus { trial, .. } => {
                let b = &planned[trial - 1].target.bbox;
                let (x, y) = geometry().to_screen((b.x0 + b.x1) / 2.0, (b.y0 + b.y1) / 2.0);
                click(&mut m, x, y, t_ms)
            }
            Screen::Pause => key(&mut m, Key::Continue, t_ms),
            Screen::ParticipantFields => m.participant_given(t_ms * MS),
            _ => click(&mut m, cx, cy, t_ms),
        };
        screen = shows(&out).pop().expect("every answer brings a new screen");
    }
    seen
}

/// Whether `actions` changed anything a subject sees or the data holds.
fn moved(actions: &[Action]) -> bool {
    actions
        .iter()
        .any(|a| matches!(a, Action::Show(_) | Action::Record(_) | Action::Finish(_)))
}

#[test]
fn the_input_a_screen_declares_is_the_input_the_machine_takes() {
    let all = [
        Key::Escape,
        Key::Continue,
        Key::Quit,
        Key::Agree,
        Key::Decline,
        Key::ScrollUp,
        Key::ScrollDown,
        Key::Other,
    ];
    let screens = every_screen_of_a_full_session();
    let names: std::collections::BTreeSet<&str> =
        screens.iter().map(|(s, _, _)| s.name()).collect();
    assert_eq!(names.len(), 9, "every screen but the end is met: {names:?}");
    for (screen, machine, t_ns) in &screens {
        let input = screen.input();
        for key in all {
            let mut m = machine.clone();
            let out = m.handle(Event::KeyPressed {
                key,
                t_ns: t_ns + 1_500 * MS,
            });
            // Scrolling past either end of the consent text stays put.
            let at_edge = matches!(
                (screen, key),
                (Screen::Consent { paragraph: 0 }, Key::ScrollUp)
                    | (Screen::Consent { paragraph: 2 }, Key::ScrollDown)
            );
            let expected = input.keys.contains(&key) && !at_edge;
            assert_eq!(moved(&out), expected, "{key:?} on {screen:?}: {out:?}");
        }
        let (cx, cy) = geometry().centre();
        let mut m = machine.clone();
        let out = m.handle(Event::MouseClicked {
            x_px: cx,
            y_px: cy,
            t_ns: t_ns + 1_500 * MS,
        });
        match input.click {
            ClickMeaning::Nothing => assert!(!moved(&out), "click on {screen:?}: {out:?}"),
            ClickMeaning::Continue => assert!(moved(&out), "click on {screen:?}: {out:?}"),
            // Off the dot and off every target (a misclick, until a hit),
            // nothing moves; where it lands decides.
            ClickMeaning::Position => {
                let mut m = machine.clone();
                let off = m.handle(Event::MouseClicked {
                    x_px: 1.0,
                    y_px: 1.0,
                    t_ns: t_ns + 1_500 * MS,
                });
                assert!(!moved(&off), "click off on {screen:?}: {off:?}");
                if matches!(screen, Screen::Calibration { .. }) {
                    assert!(moved(&out), "click on the dot: {out:?}");
                }
            }
        }
    }
}

#[test]
fn a_click_ends_a_break_only_once_its_shortest_length_has_passed() {
    let (_, machine, onset_ns) = every_screen_of_a_full_session()
        .into_iter()
        .find(|(s, _, _)| matches!(s, Screen::Break { .. }))
        .expect("the session has a break");
    let (cx, cy) = geometry().centre();
    let mut m = machine.clone();
    let early = m.handle(Event::MouseClicked {
        x_px: cx,
        y_px: cy,
        t_ns: onset_ns + 999 * MS,
    });
    assert!(!moved(&early));
    assert_eq!(click_kinds(&early), [ClickKind::Early]);
    let late = m.handle(Event::MouseClicked {
        x_px: cx,
        y_px: cy,
        t_ns: onset_ns + 1_000 * MS,
    });
    assert_eq!(click_kinds(&late), [ClickKind::Continue]);
    assert!(late
        .iter()
        .any(|a| matches!(a, Action::Log(LogEntry::BreakEnd { .. }))));
    assert!(moved(&late));
}

/// A machine with a consent page of `consent_paragraphs` paragraphs and
/// participant fields.
fn consenting_machine(consent_paragraphs: usize) -> TrialMachine {
    use texsearch::experiment::flow::FlowPlan;
    machine(ResponsePolicy::UntilHit, 2).with_flow(
        FlowPlan {
            consent_paragraphs,
            participant_fields: true,
            preview: texsearch::experiment::definition::PreviewShow::None,
            ..FlowPlan::default()
        },
        true,
    )
}

#[test]
fn consent_comes_first_then_the_participant_fields_then_the_instructions() {
    let mut m = consenting_machine(2);
    assert_eq!(shows(&m.start()), [Screen::Consent { paragraph: 0 }]);
    assert!(!m.awaits_fields());
    // Fields handed over while consent is up change nothing.
    assert!(m.participant_given(500 * MS).is_empty());
    frame(&mut m, 1_000);
    let agreed = key(&mut m, Key::Agree, 2_000);
    assert_eq!(shows(&agreed), [Screen::ParticipantFields]);
    assert!(m.awaits_fields());
    // No input leaves the fields screen: only the fields do.
    frame(&mut m, 2_100);
    for k in [
        Key::Continue,
        Key::Escape,
        Key::Agree,
        Key::Decline,
        Key::Quit,
    ] {
        assert!(shows(&key(&mut m, k, 2_200)).is_empty(), "{k:?}");
    }
    assert!(shows(&click(&mut m, 100.0, 50.0, 2_300)).is_empty());
    assert_eq!(Screen::ParticipantFields.input().keys, []);
    let given = m.participant_given(9_000 * MS);
    assert_eq!(shows(&given), [Screen::Instructions]);
    assert!(given.contains(&Action::Log(LogEntry::ParticipantFields {
        t_ns: 9_000 * MS
    })));
    assert!(!m.awaits_fields());
    // Given once: a second answer is not taken.
    assert!(m.participant_given(9_500 * MS).is_empty());
}

#[test]
fn declining_ends_the_session_before_any_field_is_asked() {
    let mut m = consenting_machine(1);
    m.start();
    frame(&mut m, 1_000);
    let out = key(&mut m, Key::Decline, 2_000);
    assert_eq!(shows(&out), [Screen::End]);
    assert!(out.contains(&Action::Finish(SessionStatus::Declined)));
    assert!(m.participant_given(3_000 * MS).is_empty());
}

#[test]
fn without_consent_the_fields_come_first_and_once_given_they_are_skipped() {
    let mut m = consenting_machine(0);
    assert_eq!(shows(&m.start()), [Screen::ParticipantFields]);
    let mut resumed = consenting_machine(0).with_fields_given(true);
    assert_eq!(shows(&resumed.start()), [Screen::Instructions]);
    let mut agreed_before =
        consenting_machine(3).with_flow(consenting_machine(3).flow().clone(), false);
    assert_eq!(shows(&agreed_before.start()), [Screen::ParticipantFields]);
}
