//! The timing of one run: frame intervals, stimulus-onset latencies and
//! dropped frames, summarised for the sidecar and the terminal.

use serde::{Deserialize, Serialize};

/// The timing of one run: what a methods section reports and what should
/// make an experimenter look twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    /// The refresh interval the geometry assumes, seconds.
    pub nominal_refresh_interval_s: f64,
    /// Mean interval between consecutive frames of one screen, seconds.
    pub refresh_interval_mean_s: Option<f64>,
    /// Their standard deviation, seconds.
    pub refresh_interval_sd_s: Option<f64>,
    /// Frame intervals measured.
    pub frame_intervals: u64,
    /// Accepted calibration click to stimulus onset: median, seconds.
    pub onset_latency_median_s: Option<f64>,
    /// And the largest, seconds.
    pub onset_latency_max_s: Option<f64>,
    /// Dropped frames while stimuli were up, over the run's trials.
    pub dropped_frames: u32,
    /// The trial with the most dropped frames, if any dropped.
    pub worst_trial: Option<usize>,
    /// Its dropped frames.
    pub worst_trial_dropped_frames: u32,
    /// Trials in the run.
    pub trials: usize,
}

impl TimingSummary {
    /// The summary as lines for the terminal; the last is a warning when
    /// any stimulus dropped frames.
    #[must_use]
    pub fn lines(&self) -> Vec<String> {
        let ms = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{:.2} ms", v * 1e3));
        let mut lines = vec![
            format!(
                "refresh interval: mean {}, SD {} over {} intervals (nominal {:.2} ms)",
                ms(self.refresh_interval_mean_s),
                ms(self.refresh_interval_sd_s),
                self.frame_intervals,
                self.nominal_refresh_interval_s * 1e3
            ),
            format!(
                "stimulus onset after the calibration click: median {}, max {} ({} trials)",
                ms(self.onset_latency_median_s),
                ms(self.onset_latency_max_s),
                self.trials
            ),
        ];
        match self.worst_trial {
            Some(trial) => {
                lines.push(format!(
                    "dropped frames: {} in total, most in trial {trial} ({})",
                    self.dropped_frames, self.worst_trial_dropped_frames
                ));
                lines.push(format!(
                    "warning: stimuli dropped {} frames; check the display and the machine's load",
                    self.dropped_frames
                ));
            }
            None => lines.push("dropped frames: none".into()),
        }
        lines
    }
}

/// Frame intervals and trials of one run, for its [`TimingSummary`].
#[derive(Debug, Clone, Default)]
pub(super) struct TimingStats {
    last_frame_ns: Option<u64>,
    intervals: u64,
    sum_s: f64,
    sum_sq_s2: f64,
    pub(super) latencies_s: Vec<f64>,
    pub(super) dropped: Vec<(usize, u32)>,
}

impl TimingStats {
    /// A frame at `t_ns`; `new_screen` when a screen was asked for since
    /// the last frame (the render thread restarts pacing then).
    pub(super) fn frame(&mut self, t_ns: u64, new_screen: bool) {
        if let (Some(last), false) = (self.last_frame_ns, new_screen) {
            let i = t_ns.saturating_sub(last) as f64 / 1e9;
            self.intervals += 1;
            self.sum_s += i;
            self.sum_sq_s2 += i * i;
        }
        self.last_frame_ns = Some(t_ns);
    }

    pub(super) fn summary(&self, refresh_hz: f64) -> TimingSummary {
        let n = self.intervals as f64;
        let mean = (self.intervals > 0).then(|| self.sum_s / n);
        let sd = mean
            .filter(|_| self.intervals > 1)
            .map(|m| ((self.sum_sq_s2 - n * m * m) / (n - 1.0)).max(0.0).sqrt());
        let mut lat = self.latencies_s.clone();
        lat.sort_by(f64::total_cmp);
        let median = (!lat.is_empty()).then(|| {
            let k = lat.len();
            if k % 2 == 1 {
                lat[k / 2]
            } else {
                (lat[k / 2 - 1] + lat[k / 2]) / 2.0
            }
        });
        let worst = self
            .dropped
            .iter()
            .filter(|d| d.1 > 0)
            .max_by_key(|d| (d.1, std::cmp::Reverse(d.0)));
        TimingSummary {
            nominal_refresh_interval_s: 1.0 / refresh_hz,
            refresh_interval_mean_s: mean,
            refresh_interval_sd_s: sd,
            frame_intervals: self.intervals,
            onset_latency_median_s: median,
            onset_latency_max_s: lat.last().copied(),
            dropped_frames: self.dropped.iter().map(|d| d.1).sum(),
            worst_trial: worst.map(|d| d.0),
            worst_trial_dropped_frames: worst.map_or(0, |d| d.1),
            trials: self.dropped.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timing_summary_measures_intervals_within_screens_and_names_the_worst_trial() {
        let mut t = TimingStats::default();
        // Screen 1: frames 10 ms apart; screen 2 starts after a 500 ms gap
        // that is not a frame interval; then 20 ms.
        for (ns, new) in [
            (0, true),
            (10, false),
            (20, false),
            (520, true),
            (540, false),
        ] {
            t.frame(ns * 1_000_000, new);
        }
        t.latencies_s = vec![0.03, 0.01, 0.02, 0.05];
        t.dropped = vec![(1, 0), (2, 3), (3, 3), (4, 1)];
        let s = t.summary(100.0);
        assert_eq!(s.frame_intervals, 3);
        assert!((s.refresh_interval_mean_s.unwrap() - 0.04 / 3.0).abs() < 1e-12);
        // SD of 10, 10, 20 ms: sqrt(((−10/3)² · 2 + (20/3)²) / 2) ms = 5.7735 ms.
        assert!((s.refresh_interval_sd_s.unwrap() - 0.005_773_5).abs() < 1e-7);
        assert_eq!(s.onset_latency_median_s, Some(0.025));
        assert_eq!(s.onset_latency_max_s, Some(0.05));
        assert_eq!(
            (
                s.dropped_frames,
                s.worst_trial,
                s.worst_trial_dropped_frames
            ),
            (7, Some(2), 3)
        );
        assert!((s.nominal_refresh_interval_s - 0.01).abs() < 1e-15);
        let lines = s.lines();
        assert!(lines.last().unwrap().starts_with("warning:"), "{lines:?}");

        let clean = TimingStats {
            dropped: vec![(1, 0)],
            ..TimingStats::default()
        }
        .summary(60.0);
        assert_eq!(clean.worst_trial, None);
        assert!(clean.lines().iter().all(|l| !l.starts_with("warning")));
    }
}
