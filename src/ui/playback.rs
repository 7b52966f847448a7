//! Video playback as a small state machine, pure so that it is tested
//! without a window: playing or paused, a rate of 0.1×–2×, a direction,
//! and a span to loop in (a kick or the mean window). `advance` moves the
//! cursor by real time × rate; the screens draw the frame nearest it.
//! The keys follow Kinovea and the editing programs: J/K/L reverse, pause,
//! forward (L again goes faster, J again faster backwards), space
//! play/pause.

/// The rate chooser's presets, slowest first (the slider covers between).
pub const RATES: [f64; 5] = [0.1, 0.25, 0.5, 1.0, 2.0];
pub const MIN_RATE: f64 = 0.1;
pub const MAX_RATE: f64 = 2.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Direction {
    #[default]
    Forward,
    Reverse,
}

/// What the loop spans (the screens name it; the times are in `loop_span`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopOn {
    /// Kick `i` of the run's kick list (0-based).
    Kick(usize),
    MeanWindow,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Playback {
    pub playing: bool,
    /// Within `MIN_RATE..=MAX_RATE`; set through `set_rate`.
    rate: f64,
    pub direction: Direction,
    /// While set, playback wraps inside this span (seconds, start < end).
    loop_span: Option<(f64, f64)>,
    pub loop_on: Option<LoopOn>,
}

impl Default for Playback {
    fn default() -> Self {
        Self {
            playing: false,
            rate: 1.0,
            direction: Direction::Forward,
            loop_span: None,
            loop_on: None,
        }
    }
}

impl Playback {
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Sets the rate, held to 0.1×–2× (a non-finite rate is ignored).
    pub fn set_rate(&mut self, r: f64) {
        if r.is_finite() {
            self.rate = r.clamp(MIN_RATE, MAX_RATE);
        }
    }

    pub fn loop_span(&self) -> Option<(f64, f64)> {
        self.loop_span
    }

    /// Loops in `[a, b]`; an empty or non-finite span clears the loop.
    pub fn set_loop(&mut self, on: LoopOn, a: f64, b: f64) {
        if a.is_finite() && b.is_finite() && b > a {
            self.loop_span = Some((a, b));
            self.loop_on = Some(on);
        } else {
            self.clear_loop();
        }
    }

    pub fn clear_loop(&mut self) {
        self.loop_span = None;
        self.loop_on = None;
    }

    /// Space: pause, or play forward.
    pub fn toggle(&mut self) {
        if self.playing {
            self.playing = false;
        } else {
            self.playing = true;
            self.direction = Direction::Forward;
        }
    }

    /// K.
    pub fn pause(&mut self) {
        self.playing = false;
    }

    /// L: play forward; while playing forward, the next faster preset.
    pub fn forward(&mut self) {
        self.shuttle(Direction::Forward);
    }

    /// J: play backwards; while playing backwards, the next faster preset.
    pub fn reverse(&mut self) {
        self.shuttle(Direction::Reverse);
    }

    fn shuttle(&mut self, d: Direction) {
        if self.playing && self.direction == d {
            self.rate = faster(self.rate);
        } else {
            self.playing = true;
            self.direction = d;
        }
    }

    /// The cursor `dt_s` of real time later. Without a loop, playback stops
    /// at either end of `range`; with one, it wraps inside the span (a
    /// cursor outside the span starts at its near end for the direction).
    pub fn advance(&mut self, cursor_s: f64, dt_s: f64, range: (f64, f64)) -> f64 {
        if !self.playing || !dt_s.is_finite() || dt_s <= 0.0 {
            return cursor_s;
        }
        let step = dt_s * self.rate;
        let fwd = self.direction == Direction::Forward;
        if let Some((a, b)) = self.loop_span {
            let len = b - a;
            if cursor_s < a || cursor_s > b {
                return if fwd { a } else { b };
            }
            return if fwd {
                let x = cursor_s + step;
                if x > b { a + (x - b) % len } else { x }
            } else {
                let x = cursor_s - step;
                if x < a { b - (a - x) % len } else { x }
            };
        }
        let (lo, hi) = range;
        let x = if fwd {
            cursor_s + step
        } else {
            cursor_s - step
        };
        if x >= hi && fwd {
            self.playing = false;
            hi
        } else if x <= lo && !fwd {
            self.playing = false;
            lo
        } else {
            x.clamp(lo, hi)
        }
    }
}

/// The next preset above `r`, or the top rate.
pub fn faster(r: f64) -> f64 {
    RATES
        .iter()
        .copied()
        .find(|&p| p > r + 1e-9)
        .unwrap_or(MAX_RATE)
}

/// The kick whose span holds `t` (start inclusive), else the one whose
/// start is nearest; `spans` are (start, end), in time order.
pub fn kick_at(spans: &[(f64, f64)], t: f64) -> Option<usize> {
    spans
        .iter()
        .position(|&(a, b)| t >= a && t < b)
        .or_else(|| {
            (0..spans.len())
                .min_by(|&i, &j| (spans[i].0 - t).abs().total_cmp(&(spans[j].0 - t).abs()))
        })
}

/// The next kick start after `t` (`forward`) or the last one before it
/// (a start within 1 ms of `t` counts as the current one, not the next).
pub fn next_kick_start(starts: &[f64], t: f64, forward: bool) -> Option<f64> {
    const SAME_S: f64 = 1e-3;
    if forward {
        starts.iter().copied().find(|&s| s > t + SAME_S)
    } else {
        starts.iter().copied().rev().find(|&s| s < t - SAME_S)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RANGE: (f64, f64) = (100.0, 112.0);

    fn playing() -> Playback {
        let mut p = Playback::default();
        p.toggle();
        p
    }

    #[test]
    fn plays_at_the_rate_and_stops_at_the_end() {
        let mut p = playing();
        p.set_rate(0.25);
        let c = p.advance(101.0, 0.4, RANGE);
        assert!((c - 101.1).abs() < 1e-12, "{c}");
        let end = p.advance(111.95, 0.4, RANGE);
        assert_eq!(end, 112.0);
        assert!(!p.playing);
        // Paused: the cursor stays.
        assert_eq!(p.advance(105.0, 0.4, RANGE), 105.0);
    }

    #[test]
    fn reverse_at_the_start_stops() {
        let mut p = Playback::default();
        p.reverse();
        assert!(p.playing && p.direction == Direction::Reverse);
        let c = p.advance(101.0, 0.5, RANGE);
        assert!((c - 100.5).abs() < 1e-12, "{c}");
        assert_eq!(p.advance(100.2, 0.5, RANGE), 100.0);
        assert!(!p.playing);
    }

    #[test]
    fn the_loop_wraps_both_ways() {
        let mut p = playing();
        p.set_loop(LoopOn::Kick(3), 102.0, 102.6);
        // 102.5 + 0.3 passes the end by 0.2: back to 102.2.
        let c = p.advance(102.5, 0.3, RANGE);
        assert!((c - 102.2).abs() < 1e-9, "{c}");
        assert!(p.playing);
        // Outside the span: start at its beginning.
        assert_eq!(p.advance(107.0, 0.01, RANGE), 102.0);
        p.reverse();
        let c = p.advance(102.1, 0.3, RANGE);
        assert!((c - 102.4).abs() < 1e-9, "{c}");
        assert_eq!(p.advance(101.0, 0.01, RANGE), 102.6);
        // Many spans in one step still land inside.
        p.forward();
        p.set_rate(2.0);
        let c = p.advance(102.0, 1.0, RANGE);
        assert!((c - 102.2).abs() < 1e-9, "{c}");
        p.clear_loop();
        assert!(p.advance(102.0, 1.0, RANGE) > 103.9);
    }

    #[test]
    fn rate_is_held_to_its_bounds_and_l_speeds_up() {
        let mut p = Playback::default();
        p.set_rate(5.0);
        assert_eq!(p.rate(), MAX_RATE);
        p.set_rate(0.01);
        assert_eq!(p.rate(), MIN_RATE);
        p.set_rate(f64::NAN);
        assert_eq!(p.rate(), MIN_RATE);
        p.set_rate(0.3);
        // The first L plays at the chosen rate, each next one faster.
        p.forward();
        assert_eq!(p.rate(), 0.3);
        let mut seen = Vec::new();
        for _ in 0..4 {
            p.forward();
            seen.push(p.rate());
        }
        assert_eq!(seen, [0.5, 1.0, 2.0, 2.0]);
        // J while going forward turns round at the same rate.
        p.reverse();
        assert_eq!((p.direction, p.rate()), (Direction::Reverse, 2.0));
        p.pause();
        assert!(!p.playing);
        // A bad loop span clears the loop.
        p.set_loop(LoopOn::MeanWindow, 3.0, 3.0);
        assert_eq!(p.loop_span(), None);
    }

    #[test]
    fn kick_under_the_cursor_and_the_next_one() {
        let spans = [(100.0, 100.6), (100.6, 101.3), (101.3, 101.9)];
        assert_eq!(kick_at(&spans, 100.7), Some(1));
        assert_eq!(kick_at(&spans, 100.6), Some(1));
        assert_eq!(kick_at(&spans, 99.0), Some(0));
        assert_eq!(kick_at(&spans, 105.0), Some(2));
        assert_eq!(kick_at(&[], 105.0), None);
        let starts: Vec<f64> = spans.iter().map(|s| s.0).collect();
        assert_eq!(next_kick_start(&starts, 100.6, true), Some(101.3));
        assert_eq!(next_kick_start(&starts, 100.6, false), Some(100.0));
        assert_eq!(next_kick_start(&starts, 100.7, false), Some(100.6));
        assert_eq!(next_kick_start(&starts, 101.5, true), None);
    }
}
