//! 50 simulated participants at once through the real `texsearch serve`
//! (its own listener, a child process), each the whole flow of the shipped
//! experiment: the participant fields, consent, instructions, target
//! previews, practice with feedback, a break and the end, on a page clock
//! five times faster than real time. Every participant finishes, every
//! acknowledged click and key is in their event log once and every trial
//! in their CSV once. `cargo bench --bench online` runs 1,000 in real time.

mod online_flow;
mod online_support;

use online_flow::{check_on_disk, participant, quantile, Pace};
use online_support::{Server, Study};

const PARTICIPANTS: usize = 50;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_participants_through_the_whole_flow_lose_nothing() {
    let study = Study::shipped(9);
    let server = Server::start(&study, 0, PARTICIPANTS);
    let base = server.url("");
    let client = online_flow::client(PARTICIPANTS);
    let pace = Pace {
        speed: 5.0,
        flush_ms: 400.0,
        ..Pace::default()
    };
    let tasks: Vec<_> = server
        .invitations
        .iter()
        .map(|(_, token)| {
            tokio::spawn(participant(
                client.clone(),
                base.clone(),
                token.clone(),
                pace,
                Study::target_of,
            ))
        })
        .collect();
    let mut outcomes = Vec::new();
    for t in tasks {
        outcomes.push(t.await.unwrap().unwrap_or_else(|e| panic!("{e}")));
    }
    let mut latencies: Vec<f64> = outcomes
        .iter()
        .flat_map(|o| o.latencies_ms.iter().copied())
        .collect();
    latencies.sort_by(f64::total_cmp);
    eprintln!(
        "{PARTICIPANTS} participants, {} batches: acknowledgement p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        latencies.len(),
        quantile(&latencies, 0.5),
        quantile(&latencies, 0.99),
        latencies[latencies.len() - 1]
    );
    for ((subject, _), outcome) in server.invitations.iter().zip(&outcomes) {
        for kind in [
            "consent",
            "instructions",
            "preview",
            "calibration",
            "stimulus",
            "feedback",
            "break",
            "end",
        ] {
            assert!(
                outcome.screens.contains_key(kind),
                "{subject} never saw a {kind} screen: {:?}",
                outcome.screens
            );
        }
        assert!(outcome.asked_fields, "{subject} was not asked the fields");
        check_on_disk(&study.data_dir(), subject, outcome).unwrap_or_else(|e| panic!("{e}"));
    }
}
