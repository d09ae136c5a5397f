//! Live progress of a run: on a terminal an `indicatif` bar (episodes done / total,
//! agent-steps/s, ETA, SR so far per strategy); otherwise (CI logs) at most one line a minute,
//! never a line per episode.

use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

use ferret_components::episode::EpisodeResult;

/// Where progress goes.
pub enum ProgressSink {
    /// Nothing.
    Off,
    /// A bar redrawn in place (stderr on a terminal).
    Bar(indicatif::ProgressBar),
    /// Lines, at most one per `interval` (stderr when it is not a terminal).
    Lines {
        /// Where the lines are written.
        out: Box<dyn Write + Send>,
        /// Shortest time between two lines.
        interval: Duration,
    },
}

/// Shortest time between two progress lines in a log.
pub const LOG_INTERVAL: Duration = Duration::from_secs(60);

/// A run's progress.
pub struct Progress {
    sink: ProgressSink,
    total: usize,
    done: usize,
    agent_steps: u64,
    start: Instant,
    last_line: Instant,
    last_message: Option<Instant>,
    /// Successes and episodes finished per strategy label.
    sr: BTreeMap<String, (u32, u32)>,
}

impl Progress {
    /// Progress of `total` jobs: a bar on a terminal, lines otherwise, nothing when `on` is
    /// false.
    pub fn for_stderr(total: usize, on: bool) -> Progress {
        use std::io::IsTerminal;
        let sink = if !on {
            ProgressSink::Off
        } else if std::io::stderr().is_terminal() {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} episodes · {elapsed_precise} · eta {eta} · {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            ProgressSink::Bar(bar)
        } else {
            ProgressSink::Lines {
                out: Box::new(std::io::stderr()),
                interval: LOG_INTERVAL,
            }
        };
        Progress::new(total, sink, Instant::now())
    }

    /// Progress of `total` jobs into `sink`, started at `now`.
    pub fn new(total: usize, sink: ProgressSink, now: Instant) -> Progress {
        Progress {
            sink,
            total,
            done: 0,
            agent_steps: 0,
            start: now,
            last_line: now,
            last_message: None,
            sr: BTreeMap::new(),
        }
    }

    /// One simulation step at `now` that moved `agents` agents.
    pub fn step(&mut self, agents: usize, now: Instant) {
        self.agent_steps += agents as u64;
        self.refresh(now);
    }

    /// An episode finished.
    pub fn finished(&mut self, result: &EpisodeResult, now: Instant) {
        self.done += 1;
        let e = self.sr.entry(result.strategy.clone()).or_default();
        e.0 += (result.success > 0.5) as u32;
        e.1 += 1;
        if let ProgressSink::Bar(bar) = &self.sink {
            bar.inc(1);
        }
        self.refresh(now);
    }

    /// Agent-steps per second so far.
    pub fn rate(&self, now: Instant) -> f64 {
        self.agent_steps as f64 / now.duration_since(self.start).as_secs_f64().max(1e-9)
    }

    /// `fbe 0.45 · stubborn 0.60`: SR so far per strategy.
    fn sr_text(&self) -> String {
        self.sr
            .iter()
            .map(|(label, (s, n))| format!("{label} {:.2}", *s as f64 / (*n).max(1) as f64))
            .collect::<Vec<_>>()
            .join(" · ")
    }

    fn refresh(&mut self, now: Instant) {
        match &self.sink {
            ProgressSink::Off => {}
            ProgressSink::Bar(bar) => {
                // The message is rebuilt a few times a second, not every step.
                if self
                    .last_message
                    .is_none_or(|t| now.duration_since(t) >= Duration::from_millis(250))
                {
                    bar.set_message(format!(
                        "{:.0} agent-steps/s · SR {}",
                        self.rate(now),
                        self.sr_text()
                    ));
                    self.last_message = Some(now);
                }
            }
            ProgressSink::Lines { interval, .. } => {
                if now.duration_since(self.last_line) >= *interval {
                    let line = self.line(now);
                    self.last_line = now;
                    if let ProgressSink::Lines { out, .. } = &mut self.sink {
                        let _ = writeln!(out, "{line}");
                    }
                }
            }
        }
    }

    /// The log line: done / total, rate, elapsed, ETA, SR per strategy.
    fn line(&self, now: Instant) -> String {
        let elapsed = now.duration_since(self.start).as_secs_f64();
        let eta = if self.done == 0 {
            "unknown".to_string()
        } else {
            minutes(elapsed * (self.total - self.done.min(self.total)) as f64 / self.done as f64)
        };
        format!(
            "progress: {}/{} episodes, {:.0} agent-steps/s, {} elapsed, eta {eta}; SR {}",
            self.done,
            self.total,
            self.rate(now),
            minutes(elapsed),
            self.sr_text()
        )
    }

    /// Clears the bar.
    pub fn finish(self) {
        if let ProgressSink::Bar(bar) = self.sink {
            bar.finish_and_clear();
        }
    }
}

/// `3m20s`.
fn minutes(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}m{:02}s", s / 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A writer the test can read back.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_log_gets_at_most_a_line_a_minute_whatever_the_episode_rate() {
        let buf = Shared::default();
        let t0 = Instant::now();
        let sink = ProgressSink::Lines {
            out: Box::new(buf.clone()),
            interval: LOG_INTERVAL,
        };
        let mut p = Progress::new(3000, sink, t0);
        let mut r = EpisodeResult::default();
        // 3000 episodes over 5½ simulated minutes, 40 steps of 50 agents between each.
        for k in 0..3000u64 {
            for s in 0..40u64 {
                p.step(50, t0 + Duration::from_millis(k * 110 + s * 2));
            }
            r.strategy = if k % 2 == 0 { "fbe" } else { "random" }.into();
            r.success = (k % 4 == 0) as u8 as f64;
            p.finished(&r, t0 + Duration::from_millis(k * 110 + 100));
        }
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5, "{text}");
        // Each line says how far, how fast, how long and the SR per strategy.
        assert!(
            lines[0].starts_with("progress: 545/3000 episodes"),
            "{}",
            lines[0]
        );
        assert!(
            lines[0].contains("SR fbe 0.50 · random 0.00"),
            "{}",
            lines[0]
        );
        assert!(
            lines[0].contains("1m00s elapsed, eta 4m30s"),
            "{}",
            lines[0]
        );
    }
}
