//! Plausibility of what the DAQ box sends (issue 13, "a device that lies").
//!
//! The CRC proves that a frame arrived as the box sent it, not that its
//! contents are true. Every sample is checked here against what the box
//! can physically do, with bounds derived from its nominal sample period
//! `P`, its ADC width and the tow line's encoder:
//!
//! * **Device time against the sequence numbers.** Between two samples `n`
//!   frames apart the device clock must advance `n·P` within
//!   [`CLOCK_TOLERANCE`] of `n·P` plus half a period (any crystal or RC
//!   oscillator is far better than 1 %; the half period covers a box that
//!   stamps at readout rather than at conversion). A step outside that is a
//!   *timestamp jump*: the samples after it start a new clock segment (its
//!   own fit), so one fit never spans a jump. If the very next sample fits
//!   the segment before the jump again, the jump was a glitch of a few
//!   samples: the old segment resumes and the glitched samples are flagged.
//! * **Sequence numbers against device time.** A sequence step larger than
//!   the elapsed host time (arrival clock) plus [`HOST_SLACK_S`] allows, with
//!   the device time advancing normally, is a *sequence jump*: the sample is
//!   flagged and the frames "missing" are counted from the device time
//!   instead (a jump reading `2000000000 missing` is not believed). A
//!   renumbering that persists is accepted after one flagged sample.
//! * **Force counts** outside the ADC's range (24-bit blocks:
//!   −2²³ … 2²³−1; `0x7FFFFFFF` cannot come out of the converter).
//! * **Encoder steps** faster than [`MAX_LINE_SPEED_M_S`] (plus two counts
//!   of quantisation and jitter). A step that persists (a counter that
//!   jumped and counts on from there) is bridged: the jump is taken out of
//!   the derived line length, the motion on either side is kept.
//!
//! Flagged samples stay in `daq.csv` as received; they are listed in
//! `daq_flags.csv` and left out of every derived signal.

use serde::{Deserialize, Serialize};

/// Fastest tow-line speed believed, m/s. The fastest swimmers peak at about
/// 2.5 m/s within a stroke (50 m freestyle world record 20.91 s, mean
/// 2.39 m/s) and a dive enters at 4–5 m/s; 10 m/s is twice anything a
/// swimmer or an over-speed tow produces. At the default reel (0.3142 m,
/// 1000 counts per turn) that is 31.8 counts per 1 ms sample.
pub const MAX_LINE_SPEED_M_S: f64 = 10.0;
/// Device clock rate error allowed between samples (1 %).
pub const CLOCK_TOLERANCE: f64 = 0.01;
/// How far the device may run ahead of the host's arrival clock before its
/// sequence numbers or timestamps are not believed: the box's queue and the
/// host's read scheduling delay arrivals by far less.
pub const HOST_SLACK_S: f64 = 2.0;
/// A step of device time longer than the frames between explains, that the
/// host's arrival clock confirms to within this (plus 1 %), is a pause in
/// sampling (the box restarts streaming after a reconnect, its clock runs
/// on): same clock, nothing missing. A lie that moves the timestamps
/// without time passing on the host is larger than any arrival jitter.
pub const PAUSE_MATCH_S: f64 = 0.05;
/// A timestamp segment this short that ends by returning to the segment
/// before it is a glitch (its samples are flagged), not a new clock.
pub const MAX_GLITCH_SAMPLES: u64 = 64;
/// Encoder counts of quantisation and jitter always allowed.
const ENCODER_SLACK_COUNTS: f64 = 2.0;

/// Why a sample was flagged (a bit set, `daq_flags.csv`'s `reasons`).
pub mod reason {
    pub const TIMESTAMP: u8 = 1;
    pub const SEQUENCE: u8 = 2;
    pub const ENCODER: u8 = 4;
    pub const ADC: u8 = 8;

    /// Plain words for a reason set, `;`-separated.
    pub fn words(flags: u8) -> String {
        let mut v = Vec::new();
        if flags & TIMESTAMP != 0 {
            v.push("timestamp glitch");
        }
        if flags & SEQUENCE != 0 {
            v.push("sequence jump");
        }
        if flags & ENCODER != 0 {
            v.push("encoder jump");
        }
        if flags & ADC != 0 {
            v.push("force counts beyond the ADC range");
        }
        v.join(";")
    }
}

/// What the checks found in a run (`run.json`, `daq.plausibility`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct DaqPlausibility {
    /// Device-time steps that did not fit the sequence numbers.
    pub timestamp_jumps: u64,
    /// Samples of short timestamp glitches (flagged).
    pub timestamp_glitch_samples: u64,
    /// Sequence steps beyond what the elapsed time allows (flagged).
    pub sequence_jumps: u64,
    /// Samples with an encoder step beyond the line's speed (flagged).
    pub encoder_jumps: u64,
    /// Encoder jumps that persisted and were bridged.
    pub encoder_steps_bridged: u64,
    /// Samples with a force count outside the ADC's range (flagged).
    pub adc_out_of_range: u64,
    /// Samples left out of the derived signals, for any reason.
    pub flagged_samples: u64,
    /// Clock segments (one fit each).
    pub clock_segments: u64,
}

impl DaqPlausibility {
    /// One line of plain words, or `None` when nothing was found.
    pub fn flagged_summary(&self) -> Option<String> {
        let mut parts = Vec::new();
        let mut add = |n: u64, what: &str| {
            if n > 0 {
                parts.push(format!("{n} {what}"));
            }
        };
        add(self.timestamp_jumps, "timestamp jumps");
        add(self.timestamp_glitch_samples, "timestamp-glitch samples");
        add(self.sequence_jumps, "sequence jumps");
        add(self.encoder_jumps, "encoder jumps");
        add(self.encoder_steps_bridged, "encoder steps bridged");
        add(self.adc_out_of_range, "force samples beyond the ADC range");
        (!parts.is_empty()).then(|| parts.join(", "))
    }
}

/// The bounds of one box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DaqLimits {
    pub period_s: f64,
    pub adc_bits: u8,
    /// Encoder counts per second at [`MAX_LINE_SPEED_M_S`].
    pub max_counts_per_s: f64,
}

impl DaqLimits {
    pub fn new(rate_hz: f64, adc_bits: u8, metres_per_count: f64) -> Self {
        let rate_hz = if rate_hz.is_finite() && rate_hz > 0.0 {
            rate_hz
        } else {
            1000.0
        };
        let mpc = if metres_per_count.is_finite() && metres_per_count > 0.0 {
            metres_per_count
        } else {
            super::units::DaqUnits::default().metres_per_count()
        };
        Self {
            period_s: 1.0 / rate_hz,
            adc_bits: if (2..=32).contains(&adc_bits) {
                adc_bits
            } else {
                24
            },
            max_counts_per_s: MAX_LINE_SPEED_M_S / mpc,
        }
    }

    /// Inclusive range of a signed `adc_bits` converter.
    pub fn adc_range(&self) -> (i64, i64) {
        let half = 1i64 << (self.adc_bits - 1);
        (-half, half - 1)
    }
}

/// One sample as the checks see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub seq: u32,
    /// Unwrapped device time.
    pub device_s: f64,
    pub arrival_s: f64,
    pub encoder: i32,
    pub force: [i32; 3],
}

/// What happened at a sample's step from the ones before.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEvent {
    /// Device time did not fit the sequence: a new segment starts here.
    TimestampJump {
        by_s: f64,
    },
    /// The timestamps came back to the segment before a short glitch.
    Resumed {
        glitch_segment: u32,
        glitch_samples: u64,
    },
    SequenceJump {
        by: i64,
    },
    /// Sequence and device time both went back: the box restarted.
    DeviceReset,
    EncoderJump {
        by_counts: i64,
    },
    EncoderStepBridged {
        by_counts: i64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// [`reason`] bits; 0 = good.
    pub flags: u8,
    /// Clock segment of this sample.
    pub segment: u32,
    /// Frames missing before this one that the device time confirms.
    pub missing: u64,
    /// Encoder counts to subtract for the derived line length.
    pub encoder_offset: i64,
    pub events: Vec<StepEvent>,
}

#[derive(Debug, Clone, Copy)]
struct Ref {
    seq: u32,
    device_s: f64,
    arrival_s: f64,
    index: u64,
}

#[derive(Debug, Clone, Copy)]
struct EncRef {
    counts: i32,
    /// Trusted elapsed time when it was seen.
    at_s: f64,
}

/// The checks, fed one sample at a time (the reader online, the run's
/// `daq.csv` again at Stop: the same rules give the same answers).
#[derive(Debug, Clone)]
pub struct DaqChecker {
    lim: DaqLimits,
    index: u64,
    good: Option<Ref>,
    /// The segment before the current one and its last good sample, while
    /// the current one is short enough to be a glitch.
    resumable: Option<(u32, Ref)>,
    segment: u32,
    segment_start: u64,
    next_segment: u32,
    /// The previous sample, when it was a sequence jump.
    seq_suspect: Option<Ref>,
    /// Elapsed time as far as it is believed (for the encoder bound).
    trusted_s: f64,
    enc: Option<EncRef>,
    enc_suspect: Option<EncRef>,
    enc_offset: i64,
    pub counts: DaqPlausibility,
}

fn seq_step(from: u32, to: u32) -> i64 {
    i64::from(to.wrapping_sub(from) as i32)
}

impl DaqChecker {
    pub fn new(lim: DaqLimits) -> Self {
        Self {
            lim,
            index: 0,
            good: None,
            resumable: None,
            segment: 0,
            segment_start: 0,
            next_segment: 1,
            seq_suspect: None,
            trusted_s: 0.0,
            enc: None,
            enc_suspect: None,
            enc_offset: 0,
            counts: DaqPlausibility::default(),
        }
    }

    pub fn limits(&self) -> DaqLimits {
        self.lim
    }

    /// Does a step of `dseq` frames and `dt` seconds of device time fit?
    fn consistent(&self, dseq: i64, dt: f64) -> bool {
        if dseq < 1 {
            return false;
        }
        let expected = dseq as f64 * self.lim.period_s;
        (dt - expected).abs() <= CLOCK_TOLERANCE * expected + 0.5 * self.lim.period_s
    }

    fn reference(&self, o: &Observation) -> Ref {
        Ref {
            seq: o.seq,
            device_s: o.device_s,
            arrival_s: o.arrival_s,
            index: self.index,
        }
    }

    /// Samples received between `r` and the current one.
    fn between(&self, r: &Ref) -> u64 {
        self.index.saturating_sub(r.index + 1)
    }

    fn new_segment(&mut self) {
        self.segment = self.next_segment;
        self.next_segment += 1;
        self.segment_start = self.index;
        self.counts.clock_segments += 1;
    }

    /// The device time of the last sample was replaced (the reader restarts
    /// its unwrapper after a reset).
    pub fn rebase_last(&mut self, device_s: f64) {
        if let Some(g) = self.good.as_mut() {
            g.device_s = device_s;
        }
    }

    pub fn push(&mut self, o: &Observation) -> Verdict {
        let mut v = Verdict {
            flags: 0,
            segment: self.segment,
            missing: 0,
            encoder_offset: self.enc_offset,
            events: Vec::new(),
        };
        let (lo, hi) = self.lim.adc_range();
        if o.force
            .iter()
            .any(|&f| i64::from(f) < lo || i64::from(f) > hi)
        {
            v.flags |= reason::ADC;
            self.counts.adc_out_of_range += 1;
        }
        self.check_time(o, &mut v);
        self.check_encoder(o, &mut v);
        v.segment = self.segment;
        v.encoder_offset = self.enc_offset;
        if v.flags != 0 {
            self.counts.flagged_samples += 1;
        }
        self.index += 1;
        v
    }

    fn check_time(&mut self, o: &Observation, v: &mut Verdict) {
        let p = self.lim.period_s;
        let Some(g) = self.good else {
            self.good = Some(self.reference(o));
            self.counts.clock_segments = self.counts.clock_segments.max(1);
            return;
        };
        let (dseq, dt, da) = (
            seq_step(g.seq, o.seq),
            o.device_s - g.device_s,
            (o.arrival_s - g.arrival_s).max(0.0),
        );
        if self.consistent(dseq, dt) {
            v.missing = (dseq as u64 - 1).saturating_sub(self.between(&g));
            self.trusted_s += dt;
            self.good = Some(self.reference(o));
            self.seq_suspect = None;
            if self.index - self.segment_start > MAX_GLITCH_SAMPLES {
                self.resumable = None;
            }
            return;
        }
        if let Some(q) = self.seq_suspect
            && self.consistent(seq_step(q.seq, o.seq), o.device_s - q.device_s)
        {
            // The sequence jump persisted: the box renumbered; go on from it.
            self.trusted_s += o.device_s - q.device_s;
            self.good = Some(self.reference(o));
            self.seq_suspect = None;
            return;
        }
        if let Some((seg, r)) = self.resumable
            && self.consistent(seq_step(r.seq, o.seq), o.device_s - r.device_s)
        {
            // Back on the timeline before the jump: the segment in between
            // was a glitch.
            let glitch_samples = self.index - self.segment_start;
            v.events.push(StepEvent::Resumed {
                glitch_segment: self.segment,
                glitch_samples,
            });
            self.counts.timestamp_jumps += 1;
            self.counts.timestamp_glitch_samples += glitch_samples;
            self.counts.flagged_samples += glitch_samples;
            self.counts.clock_segments = self.counts.clock_segments.saturating_sub(1);
            let dseq_r = seq_step(r.seq, o.seq);
            v.missing = (dseq_r as u64 - 1).saturating_sub(self.between(&r));
            self.trusted_s += p;
            self.segment = seg;
            self.segment_start = r.index;
            self.resumable = None;
            self.good = Some(self.reference(o));
            self.seq_suspect = None;
            return;
        }
        if dseq >= 1
            && dt > dseq as f64 * p
            && (dt - da).abs() <= PAUSE_MATCH_S + CLOCK_TOLERANCE * dt
        {
            v.missing = (dseq as u64 - 1).saturating_sub(self.between(&g));
            self.trusted_s += dt;
            self.good = Some(self.reference(o));
            self.seq_suspect = None;
            return;
        }
        let seq_ok = dseq >= 1 && dseq as f64 * p <= da + HOST_SLACK_S;
        let time_ok = dt > 0.0 && dt <= da + HOST_SLACK_S;
        if !seq_ok && time_ok {
            v.flags |= reason::SEQUENCE;
            v.events.push(StepEvent::SequenceJump { by: dseq });
            self.counts.sequence_jumps += 1;
            let by_time = (dt / p).round() as u64;
            v.missing = by_time.saturating_sub(1).saturating_sub(self.between(&g));
            self.trusted_s += dt;
            self.seq_suspect = Some(self.reference(o));
            return;
        }
        if dseq < 0 && dt < 0.0 {
            v.events.push(StepEvent::DeviceReset);
            self.resumable = None;
        } else {
            v.events.push(StepEvent::TimestampJump { by_s: dt });
            self.counts.timestamp_jumps += 1;
            if seq_ok {
                v.missing = (dseq as u64 - 1).saturating_sub(self.between(&g));
            }
            self.resumable = Some((self.segment, g));
        }
        self.trusted_s += p * if seq_ok { dseq as f64 } else { 1.0 };
        self.new_segment();
        self.good = Some(self.reference(o));
        self.seq_suspect = None;
    }

    fn check_encoder(&mut self, o: &Observation, v: &mut Verdict) {
        let now = EncRef {
            counts: o.encoder,
            at_s: self.trusted_s,
        };
        let bound = |from: &EncRef| {
            self.lim.max_counts_per_s * (now.at_s - from.at_s).max(self.lim.period_s)
                + ENCODER_SLACK_COUNTS
        };
        let step = |from: &EncRef| i64::from(o.encoder) - i64::from(from.counts);
        let Some(e) = self.enc else {
            self.enc = Some(now);
            return;
        };
        if (step(&e).unsigned_abs() as f64) <= bound(&e) {
            self.enc = Some(now);
            self.enc_suspect = None;
            return;
        }
        if let Some(q) = self.enc_suspect
            && (step(&q).unsigned_abs() as f64) <= bound(&q)
        {
            // The counter jumped and counts on from there: bridge the jump.
            let by = i64::from(q.counts) - i64::from(e.counts);
            self.enc_offset += by;
            self.counts.encoder_steps_bridged += 1;
            v.events
                .push(StepEvent::EncoderStepBridged { by_counts: by });
            self.enc = Some(now);
            self.enc_suspect = None;
            return;
        }
        v.flags |= reason::ENCODER;
        v.events.push(StepEvent::EncoderJump {
            by_counts: step(&e),
        });
        self.counts.encoder_jumps += 1;
        self.enc_suspect = Some(now);
    }
}

/// The checks over a whole recorded stream (with hindsight: the samples of
/// a timestamp glitch are flagged once the old timeline resumes).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StreamChecks {
    pub flags: Vec<u8>,
    pub segment: Vec<u32>,
    pub encoder_offset: Vec<i64>,
    pub missing: u64,
    pub counts: DaqPlausibility,
}

pub fn check_stream(
    lim: DaqLimits,
    samples: impl IntoIterator<Item = Observation>,
) -> StreamChecks {
    let mut c = DaqChecker::new(lim);
    let mut out = StreamChecks::default();
    for o in samples {
        let v = c.push(&o);
        for e in &v.events {
            if let StepEvent::Resumed { glitch_segment, .. } = *e {
                for i in (0..out.segment.len()).rev() {
                    if out.segment[i] != glitch_segment {
                        break;
                    }
                    out.flags[i] |= reason::TIMESTAMP;
                }
            }
        }
        out.missing += v.missing;
        out.flags.push(v.flags);
        out.segment.push(v.segment);
        out.encoder_offset.push(v.encoder_offset);
    }
    out.counts = c.counts;
    // A glitched sample flagged for another reason too was counted twice.
    out.counts.flagged_samples = out.flags.iter().filter(|&&f| f != 0).count() as u64;
    out
}

// The checks over a recorded run's tables are the run side's.

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: DaqLimits = DaqLimits {
        period_s: 1e-3,
        adc_bits: 24,
        max_counts_per_s: 31_831.0,
    };

    /// A clean 1 kHz stream: the line moving at 2 m/s (6.4 counts/sample),
    /// arrivals in 20 ms bursts.
    fn clean(n: u32) -> Vec<Observation> {
        (0..n)
            .map(|k| Observation {
                seq: 1000 + k,
                device_s: 3.7 + k as f64 * 1e-3,
                arrival_s: 0.005 + (k / 20) as f64 * 0.02,
                encoder: (k as f64 * 6.366) as i32,
                force: [10_000, -4_000, 2_000],
            })
            .collect()
    }

    #[test]
    fn a_clean_stream_flags_nothing() {
        let c = check_stream(LIM, clean(20_000));
        assert_eq!(c.counts.flagged_samples, 0);
        assert_eq!(c.counts.timestamp_jumps, 0);
        assert_eq!(c.counts.clock_segments, 1);
        assert_eq!(c.missing, 0);
        assert!(c.counts.flagged_summary().is_none());
    }

    #[test]
    fn a_single_backward_timestamp_is_a_glitch_and_the_clock_resumes() {
        let mut s = clean(5000);
        s[2000].device_s -= 0.5;
        let c = check_stream(LIM, s);
        assert_eq!(c.flags[2000], reason::TIMESTAMP);
        assert_eq!(c.counts.flagged_samples, 1);
        assert_eq!(c.counts.timestamp_jumps, 2, "out and back");
        assert_eq!(c.counts.clock_segments, 1);
        assert_eq!(c.segment[1999], c.segment[2001]);
        assert_ne!(c.segment[2000], c.segment[2001]);
        assert_eq!(c.missing, 0);
    }

    #[test]
    fn a_lasting_forward_jump_starts_a_new_segment_and_flags_nothing() {
        let mut s = clean(5000);
        for o in &mut s[2000..] {
            o.device_s += 1000.0;
        }
        let c = check_stream(LIM, s);
        assert_eq!(c.counts.flagged_samples, 0);
        assert_eq!(c.counts.timestamp_jumps, 1);
        assert_eq!(c.counts.clock_segments, 2);
        assert!(c.segment[..2000].iter().all(|&g| g == c.segment[0]));
        assert!(c.segment[2000..].iter().all(|&g| g == c.segment[2000]));
        assert_ne!(c.segment[0], c.segment[2000]);
    }

    #[test]
    fn sequence_jumps_are_flagged_and_not_counted_as_missing() {
        let mut s = clean(5000);
        s[1000].seq = s[1000].seq.wrapping_add(2_000_000_000);
        for o in &mut s[3000..] {
            o.seq = o.seq.wrapping_add(2_000_000_000);
        }
        let c = check_stream(LIM, s);
        assert_eq!(c.flags[1000], reason::SEQUENCE);
        assert_eq!(c.flags[1001], 0);
        assert_eq!(c.flags[3000], reason::SEQUENCE);
        assert_eq!(
            c.flags[3001], 0,
            "a renumbering is accepted after one sample"
        );
        assert_eq!(c.counts.sequence_jumps, 2);
        assert_eq!(c.counts.flagged_samples, 2);
        assert_eq!(c.missing, 0);
        assert_eq!(c.counts.clock_segments, 1);
    }

    #[test]
    fn real_losses_are_still_counted() {
        let s: Vec<Observation> = clean(5000)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !(1000..1037).contains(i))
            .map(|(_, o)| o)
            .collect();
        let c = check_stream(LIM, s);
        assert_eq!(c.missing, 37);
        assert_eq!(c.counts.flagged_samples, 0);
    }

    #[test]
    fn adc_and_encoder_faults_are_flagged_and_a_lasting_encoder_step_bridged() {
        let mut s = clean(5000);
        s[100].force[1] = 0x7FFF_FFFF;
        s[200].force[0] = -8_388_609;
        s[300].force[2] = 8_388_607; // the largest 24-bit count is possible
        s[1000].encoder += 100_000;
        for o in &mut s[3000..] {
            o.encoder = o.encoder.wrapping_add(2_000_000_000);
        }
        let c = check_stream(LIM, s);
        assert_eq!(c.flags[100], reason::ADC);
        assert_eq!(c.flags[200], reason::ADC);
        assert_eq!(c.flags[300], 0);
        assert_eq!(c.flags[1000], reason::ENCODER);
        assert_eq!(c.flags[1001], 0);
        assert_eq!(c.flags[3000], reason::ENCODER);
        assert_eq!(c.flags[3001], 0);
        assert_eq!(c.counts.adc_out_of_range, 2);
        assert_eq!(c.counts.encoder_jumps, 2);
        assert_eq!(c.counts.encoder_steps_bridged, 1);
        assert_eq!(c.counts.flagged_samples, 4);
        assert_eq!(c.encoder_offset[2999], 0);
        // The jump less the one sample of motion across it.
        assert!((c.encoder_offset[3001] - 2_000_000_000).abs() <= 7);
    }

    #[test]
    fn a_pause_in_sampling_the_host_saw_keeps_the_clock() {
        let mut s = clean(4000);
        for o in &mut s[2000..] {
            o.device_s += 1.7;
            o.arrival_s += 1.7 + 0.012;
        }
        let c = check_stream(LIM, s);
        assert_eq!(c.counts.clock_segments, 1);
        assert_eq!(c.counts.timestamp_jumps, 0);
        assert_eq!(c.counts.flagged_samples, 0);
        assert_eq!(c.missing, 0);
    }

    #[test]
    fn a_reset_starts_a_new_segment_without_a_jump() {
        let mut s = clean(3000);
        for (k, o) in s[1500..].iter_mut().enumerate() {
            o.seq = k as u32;
            o.device_s = 0.001 * k as f64;
        }
        let mut c = DaqChecker::new(LIM);
        let events: Vec<StepEvent> = s.iter().flat_map(|o| c.push(o).events).collect();
        assert_eq!(events, vec![StepEvent::DeviceReset]);
        assert_eq!(c.counts.timestamp_jumps, 0);
        assert_eq!(c.counts.clock_segments, 2);
    }
}
