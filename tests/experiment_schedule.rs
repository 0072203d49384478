//! Properties of the trial schedule: latin-square balance, randomness that is
//! a pure function of (seed, subject, session), no repeated layouts.

use std::collections::{BTreeMap, BTreeSet};

use texsearch::condition::Condition;
use texsearch::experiment::definition::Assignment;
use texsearch::experiment::schedule::{Schedule, ScheduleError, SubjectId};

fn layouts(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("L{i:02}")).collect()
}

fn subject(n: u64) -> SubjectId {
    format!("{n:02}").parse().unwrap()
}

fn schedule(seed: u64, s: u64, session: u32, l: usize, a: Assignment) -> Schedule {
    Schedule::build(
        seed,
        &subject(s),
        session,
        &layouts(l),
        &Condition::THESIS,
        a,
    )
    .unwrap()
}

/// Count of (layout, condition) over the subjects `first..first + n`.
fn cells(first: u64, n: u64, l: usize) -> BTreeMap<(String, Condition), u32> {
    let mut cells = BTreeMap::new();
    for s in first..first + n {
        for t in schedule(7, s, 1, l, Assignment::LatinSquare).trials {
            *cells.entry((t.layout, t.condition)).or_insert(0) += 1;
        }
    }
    cells
}

fn per_subject_condition_counts(s: u64, l: usize) -> BTreeMap<Condition, usize> {
    let mut counts: BTreeMap<Condition, usize> =
        Condition::THESIS.iter().map(|&c| (c, 0)).collect();
    for t in schedule(7, s, 1, l, Assignment::LatinSquare).trials {
        *counts.get_mut(&t.condition).unwrap() += 1;
    }
    counts
}

#[test]
fn latin_square_balances_5_subjects_exactly() {
    for first in [1, 2, 13] {
        let cells = cells(first, 5, 20);
        assert_eq!(cells.len(), 100, "every layout in every condition");
        assert!(cells.values().all(|&n| n == 1), "{cells:?}");
    }
    for s in 1..=5 {
        assert!(per_subject_condition_counts(s, 20)
            .values()
            .all(|&n| n == 4));
    }
}

#[test]
fn latin_square_balances_20_subjects_four_times() {
    let cells = cells(1, 20, 20);
    assert_eq!(cells.len(), 100);
    assert!(cells.values().all(|&n| n == 4), "{cells:?}");
}

#[test]
fn latin_square_with_21_subjects_adds_one_subject_to_a_balanced_20() {
    // Su (2005) ran 21 subjects: 4 full rotations plus one subject.
    let cells = cells(1, 21, 20);
    assert_eq!(cells.len(), 100);
    let fives = cells.values().filter(|&&n| n == 5).count();
    assert!(cells.values().all(|&n| n == 4 || n == 5), "{cells:?}");
    assert_eq!(fives, 20, "subject 21 adds one cell per layout");
    for s in 1..=21 {
        assert!(per_subject_condition_counts(s, 20)
            .values()
            .all(|&n| n == 4));
    }
}

#[test]
fn latin_square_with_layouts_not_a_multiple_of_5_is_as_even_as_possible() {
    for l in [7, 3, 12] {
        for s in 1..=10 {
            let counts = per_subject_condition_counts(s, l);
            let (lo, hi) = (l / 5, l.div_ceil(5));
            assert!(
                counts.values().all(|&n| n == lo || n == hi),
                "L = {l}, subject {s}: {counts:?}"
            );
            assert_eq!(counts.values().sum::<usize>(), l);
        }
        // Every 5 consecutive subjects still see every layout in every condition once.
        let cells = cells(4, 5, l);
        assert_eq!(cells.len(), 5 * l);
        assert!(cells.values().all(|&n| n == 1), "L = {l}: {cells:?}");
    }
}

#[test]
fn schedules_are_a_pure_function_of_seed_subject_and_session() {
    for a in [Assignment::LatinSquare, Assignment::Random] {
        assert_eq!(schedule(5, 3, 1, 20, a), schedule(5, 3, 1, 20, a));
        let other_seed = schedule(6, 3, 1, 20, a);
        assert_ne!(schedule(5, 3, 1, 20, a).trials, other_seed.trials);
        let other_session = schedule(5, 3, 2, 20, a);
        assert_ne!(schedule(5, 3, 1, 20, a).trials, other_session.trials);
    }
}

/// (layout, condition) in presentation order.
fn pairs(s: &Schedule) -> Vec<(String, String)> {
    s.trials
        .iter()
        .map(|t| (t.layout.clone(), t.condition.to_string()))
        .collect()
}

fn owned(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
    pairs
        .iter()
        .map(|(l, c)| (l.to_string(), c.to_string()))
        .collect()
}

#[test]
fn schedules_match_an_independent_implementation_of_the_documented_derivation() {
    // Expected values computed by the Python re-derivation in
    // docs/experiment.md ("Reproducing a schedule"), which uses the
    // `cryptography` package's ChaCha20, not rand_chacha. Old sessions are
    // resumed by re-deriving their schedule, so this must never change.
    let random = schedule(20050520, 1, 1, 5, Assignment::Random);
    assert_eq!(
        pairs(&random),
        owned(&[
            ("L05", "Sharp"),
            ("L01", "Blurrier"),
            ("L04", "Blurrier"),
            ("L03", "Blurry"),
            ("L02", "Sharper"),
        ])
    );
    let square = schedule(20050520, 1, 1, 5, Assignment::LatinSquare);
    assert_eq!(
        pairs(&square),
        owned(&[
            ("L02", "Blurrier"),
            ("L05", "Sharper"),
            ("L04", "Blurry"),
            ("L01", "Sharp"),
            ("L03", "Original"),
        ])
    );
}

#[test]
fn subjects_get_different_orders_and_assignments() {
    for a in [Assignment::LatinSquare, Assignment::Random] {
        let orders: BTreeSet<Vec<String>> = (1..=10)
            .map(|s| {
                schedule(5, s, 1, 20, a)
                    .trials
                    .into_iter()
                    .map(|t| t.layout)
                    .collect()
            })
            .collect();
        assert_eq!(
            orders.len(),
            10,
            "{a:?}: every subject's layout order differs"
        );
    }
    // Latin square: consecutive subjects see a layout in different conditions.
    let by_layout = |s| -> BTreeMap<String, Condition> {
        schedule(5, s, 1, 20, Assignment::LatinSquare)
            .trials
            .into_iter()
            .map(|t| (t.layout, t.condition))
            .collect()
    };
    let (a, b) = (by_layout(1), by_layout(2));
    assert!(a.iter().all(|(l, c)| b[l] != *c));
}

#[test]
fn no_layout_is_repeated_within_a_session() {
    for a in [Assignment::LatinSquare, Assignment::Random] {
        for s in 1..=30 {
            let trials = schedule(11, s, 1, 20, a).trials;
            let distinct: BTreeSet<&str> = trials.iter().map(|t| t.layout.as_str()).collect();
            assert_eq!(distinct.len(), 20);
            let numbers: Vec<usize> = trials.iter().map(|t| t.trial).collect();
            assert_eq!(numbers, (1..=20).collect::<Vec<_>>());
        }
    }
    let twice = vec!["A".to_string(), "B".into(), "A".into()];
    assert_eq!(
        Schedule::build(
            1,
            &subject(1),
            1,
            &twice,
            &Condition::THESIS,
            Assignment::Random
        ),
        Err(ScheduleError::LayoutRepeated("A".into()))
    );
}

#[test]
fn random_assignment_draws_every_condition_about_equally() {
    let mut counts: BTreeMap<Condition, u32> = BTreeMap::new();
    for s in 1..=200 {
        for t in schedule(3, s, 1, 20, Assignment::Random).trials {
            *counts.entry(t.condition).or_insert(0) += 1;
        }
    }
    // 4000 draws, 800 expected per condition, SD ≈ 25: allow ±5 SD.
    assert_eq!(counts.len(), 5);
    assert!(
        counts.values().all(|&n| (675..=925).contains(&n)),
        "{counts:?}"
    );
    // And it is not balanced per subject the way the latin square is.
    let unbalanced = (1..=50).any(|s| {
        let mut c: BTreeMap<Condition, u32> = BTreeMap::new();
        for t in schedule(3, s, 1, 20, Assignment::Random).trials {
            *c.entry(t.condition).or_insert(0) += 1;
        }
        c.len() < 5 || c.values().any(|&n| n != 4)
    });
    assert!(unbalanced);
}

#[test]
fn latin_square_needs_numbered_subjects() {
    let id: SubjectId = "anna".parse().unwrap();
    assert!(matches!(
        Schedule::build(
            1,
            &id,
            1,
            &layouts(5),
            &Condition::THESIS,
            Assignment::LatinSquare
        ),
        Err(ScheduleError::SubjectNotNumbered(_))
    ));
    assert!(Schedule::build(
        1,
        &id,
        1,
        &layouts(5),
        &Condition::THESIS,
        Assignment::Random
    )
    .is_ok());
}
