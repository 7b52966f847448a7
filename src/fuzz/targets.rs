//! The targets: every decoder and reader that takes bytes from outside.

use super::*;

// ---------------------------------------------------------------------------
// Targets
// ---------------------------------------------------------------------------

/// A decoder or reader under test.
pub struct Target {
    pub name: &'static str,
    pub about: &'static str,
    pub kind: InputKind,
    /// Seed inputs, written by the project's own encoders and writers into
    /// the given scratch folder.
    pub corpus: fn(&Path) -> Result<Vec<Vec<u8>>, String>,
    pub structure: Option<StructureOp>,
    pub post: Option<StructureOp>,
    /// Runs one input; the folder is this target's scratch folder.
    pub run: fn(&Path, &[u8]) -> Outcome,
}

/// A scratch folder on tmpfs when there is one (each input is a file
/// write), removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> Result<Self, String> {
        static N: AtomicU64 = AtomicU64::new(0);
        let shm = Path::new("/dev/shm");
        let base =
            if shm.is_dir() && std::fs::metadata(shm).is_ok_and(|m| !m.permissions().readonly()) {
                shm.to_path_buf()
            } else {
                std::env::temp_dir()
            };
        let n = N.fetch_add(1, Ordering::Relaxed);
        let mut dir = base.join(format!("poolside-fuzz-{}-{n}-{tag}", std::process::id()));
        if std::fs::create_dir_all(&dir).is_err() {
            dir = std::env::temp_dir()
                .join(format!("poolside-fuzz-{}-{n}-{tag}", std::process::id()));
            std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        Ok(Self(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs one target: builds its corpus in a scratch folder, then fuzzes.
pub fn run_target(t: &Target, inputs: u64, seed: u64, save_dir: &Path) -> FuzzReport {
    let scratch = match Scratch::new(t.name) {
        Ok(s) => s,
        Err(e) => {
            return FuzzReport {
                target: t.name.into(),
                errors: vec![e],
                ..Default::default()
            };
        }
    };
    let seeds_dir = scratch.0.join("seeds");
    let corpus = match std::fs::create_dir_all(&seeds_dir)
        .map_err(|e| e.to_string())
        .and_then(|_| (t.corpus)(&seeds_dir))
    {
        Ok(c) => c,
        Err(e) => {
            return FuzzReport {
                target: t.name.into(),
                errors: vec![format!("building the corpus: {e}")],
                ..Default::default()
            };
        }
    };
    let work = scratch.0.clone();
    let run = t.run;
    fuzz(
        Campaign {
            name: t.name,
            corpus,
            kind: t.kind,
            structure: t.structure,
            post: t.post,
            inputs,
            seed,
            save_dir: save_dir.to_path_buf(),
        },
        |input| run(&work, input),
    )
}

/// Runs one saved input through a target (outside `catch_unwind`, so a
/// panic shows its message and backtrace).
pub fn replay(t: &Target, input: &[u8]) -> Result<Outcome, String> {
    let scratch = Scratch::new(t.name)?;
    Ok((t.run)(&scratch.0, input))
}

/// What the target makes of each unmutated seed (the first of each is a
/// whole file the project wrote, which must be accepted).
pub fn seed_outcomes(t: &Target) -> Result<Vec<Outcome>, String> {
    let scratch = Scratch::new(t.name)?;
    let seeds_dir = scratch.0.join("seeds");
    std::fs::create_dir_all(&seeds_dir).map_err(|e| e.to_string())?;
    let corpus = (t.corpus)(&seeds_dir)?;
    Ok(corpus.iter().map(|s| (t.run)(&scratch.0, s)).collect())
}

/// Runs `f` and returns the largest single allocation made meanwhile (by
/// any thread; `None` when [`TrackingAlloc`] is not installed). Excludes
/// running campaigns.
pub fn largest_allocation_during<R>(f: impl FnOnce() -> R) -> (R, Option<usize>) {
    let _one = CAMPAIGN.lock().unwrap_or_else(|e| e.into_inner());
    let tracked = allocation_tracked();
    LARGEST_ALLOC.store(0, Ordering::Relaxed);
    let r = f();
    let largest = LARGEST_ALLOC.load(Ordering::Relaxed);
    (r, tracked.then_some(largest))
}

pub fn find_target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

pub fn target_names() -> Vec<&'static str> {
    TARGETS.iter().map(|t| t.name).collect()
}

pub(super) fn accepted(ok: bool) -> Outcome {
    if ok {
        Outcome::Accepted
    } else {
        Outcome::Rejected
    }
}

/// Writes the input as `name` in `dir` (replacing the last one).
pub(super) fn as_file(dir: &Path, name: &str, input: &[u8]) -> PathBuf {
    let p = dir.join(name);
    // A failed write shows as the reader's error on a missing or old file;
    // tmpfs does not fail for inputs of at most 1 MiB.
    let _ = std::fs::write(&p, input);
    p
}

pub static TARGETS: &[Target] = &[
    Target {
        name: "daq-host",
        about: "DAQ frames as the host reads them: FrameDecoder in random chunks, then each message parsed",
        kind: InputKind::Binary,
        corpus: seeds::daq_device_stream,
        structure: Some(daq_field),
        post: Some(daq_fix_crcs),
        run: run::daq_host,
    },
    Target {
        name: "daq-device",
        about: "DAQ commands as the box reads them: FrameDecoder, then the device core answers",
        kind: InputKind::Binary,
        corpus: seeds::daq_host_commands,
        structure: Some(daq_field),
        post: Some(daq_fix_crcs),
        run: run::daq_device,
    },
    Target {
        name: "shimmer-host",
        about: "Shimmer3 replies and data packets: HostDecoder in random chunks with commands pending, packets calibrated",
        kind: InputKind::Binary,
        corpus: seeds::shimmer_device_stream,
        structure: None,
        post: None,
        run: run::shimmer_host,
    },
    Target {
        name: "shimmer-device",
        about: "Shimmer3 host commands as the simulated device reads them",
        kind: InputKind::Binary,
        corpus: seeds::shimmer_host_commands,
        structure: None,
        post: None,
        run: run::shimmer_device,
    },
    Target {
        name: "shimmer-calibration",
        about: "Shimmer3 calibration file text (DeviceCalibration::parse), re-read after writing",
        kind: InputKind::Text,
        corpus: seeds::shimmer_calibration,
        structure: None,
        post: None,
        run: run::shimmer_calibration,
    },
    Target {
        name: "daq-csv",
        about: "daq.csv through DaqTable::read (strict and tolerating a cut tail)",
        kind: InputKind::Text,
        corpus: seeds::daq_csv,
        structure: None,
        post: None,
        run: run::daq_csv,
    },
    Target {
        name: "signals-csv",
        about: "signals.csv through Signals::read",
        kind: InputKind::Text,
        corpus: seeds::signals_csv,
        structure: None,
        post: None,
        run: run::signals_csv,
    },
    Target {
        name: "video-frames-csv",
        about: "video_frames.csv through read_video_frames",
        kind: InputKind::Text,
        corpus: seeds::video_frames_csv,
        structure: None,
        post: None,
        run: run::video_frames_csv,
    },
    Target {
        name: "imu-angles-csv",
        about: "imu_angles.csv through the review screen's reader",
        kind: InputKind::Text,
        corpus: seeds::imu_angles_csv,
        structure: None,
        post: None,
        run: run::imu_angles_csv,
    },
    Target {
        name: "imu-json",
        about: "imu.json through ImuSummary::load and the inspect lines",
        kind: InputKind::Text,
        corpus: seeds::imu_json,
        structure: None,
        post: None,
        run: run::imu_json,
    },
    Target {
        name: "run-json",
        about: "run.json through RunMeta::load",
        kind: InputKind::Text,
        corpus: seeds::run_json,
        structure: None,
        post: None,
        run: run::run_json,
    },
    Target {
        name: "calibration-json",
        about: "force calibration JSON through ForceCalibration::load",
        kind: InputKind::Text,
        corpus: seeds::calibration_json,
        structure: None,
        post: None,
        run: run::calibration_json,
    },
    Target {
        name: "results-json",
        about: "results.json through Results::read, re-read after writing",
        kind: InputKind::Text,
        corpus: seeds::results_json,
        structure: None,
        post: None,
        run: run::results_json,
    },
    Target {
        name: "avi",
        about: "video.avi through AviReader::open, every frame read, the first decoded",
        kind: InputKind::Binary,
        corpus: seeds::avi,
        structure: Some(avi_field),
        post: None,
        run: run::avi,
    },
];

// ---------------------------------------------------------------------------
// Target bodies
// ---------------------------------------------------------------------------

pub(super) mod run {
    use super::{Outcome, SplitMix64, accepted, as_file, chunked, fnv1a};
    use std::hint::black_box;
    use std::path::Path;

    pub fn daq_host(_: &Path, input: &[u8]) -> Outcome {
        use crate::protocol::daq::{DeviceMessage, FrameDecoder};
        let mut dec = FrameDecoder::new();
        let mut good = 0u64;
        chunked(input, |c| {
            dec.push(c, |f| match DeviceMessage::from_frame(&f) {
                Ok(DeviceMessage::Ident(i)) => {
                    black_box(i.board_name());
                    good += 1;
                }
                Ok(DeviceMessage::Sample(s)) => {
                    black_box(s.led());
                    good += 1;
                }
                Ok(m) => {
                    black_box(m.to_frame());
                    good += 1;
                }
                Err(e) => {
                    black_box(e.to_string());
                }
            });
        });
        black_box(dec.stats);
        accepted(good > 0)
    }

    pub fn daq_device(_: &Path, input: &[u8]) -> Outcome {
        use crate::protocol::daq::{FrameDecoder, MAX_FRAME};
        use crate::protocol::daq_device::{DeviceCore, Inputs};
        let mut core = DeviceCore::new(7, [1, 0, 0], "poolside-fuzz", 24);
        let mut dec = FrameDecoder::new();
        let mut out = [0u8; MAX_FRAME];
        let mut t_us = 0u32;
        let mut good = 0u64;
        chunked(input, |c| {
            dec.push(c, |f| {
                let reply = core.on_frame(&f);
                black_box(reply.to_frame().encode(&mut out));
                good += 1;
            });
            t_us = t_us.wrapping_add(core.period_us());
            if let Some(s) = core.sample(t_us, &Inputs::default()) {
                black_box(s.to_frame().encode(&mut out));
            }
            black_box(core.outputs());
        });
        accepted(good > 0)
    }

    /// What the reader sends, in order; the decoder is told of each one at
    /// a point in the stream chosen by the input (so replies come early,
    /// late, or unasked).
    pub fn shimmer_script() -> [crate::protocol::shimmer::HostCommand; 8] {
        use crate::protocol::shimmer::{HostCommand, sampling_ticks, sensor_bits};
        [
            HostCommand::GetFirmwareVersion,
            HostCommand::EnableStatusAck(false),
            HostCommand::SetSamplingRate {
                ticks: sampling_ticks(512.0),
            },
            HostCommand::SetSensors {
                bits: sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG,
            },
            HostCommand::Inquiry,
            HostCommand::GetSamplingRate,
            HostCommand::StartStreaming,
            HostCommand::StopStreaming,
        ]
    }

    pub fn shimmer_host(_: &Path, input: &[u8]) -> Outcome {
        use crate::protocol::shimmer::{
            DeviceCalibration, HostDecoder, HostEvent, SensorRanges, TimestampUnwrapper, WireFormat,
        };
        let h = fnv1a(input);
        let wire = if h & 1 == 0 {
            WireFormat::PYSHIMMER
        } else {
            WireFormat::SHIMMER3_FIRMWARE
        };
        let mut dec = HostDecoder::with_wire_format(wire);
        let script = shimmer_script();
        let mut next_cmd = 0;
        let mut cal =
            DeviceCalibration::default().select(&SensorRanges::from_config_bytes(&[0; 4]));
        let mut clock = TimestampUnwrapper::new();
        let mut packets = 0u64;
        let mut on_events = |dec: &HostDecoder, events: Vec<HostEvent>| {
            for e in events {
                match e {
                    HostEvent::Inquiry(i) => {
                        cal = DeviceCalibration::default().select(&i.sensor_ranges());
                        black_box(i);
                    }
                    HostEvent::Data(p) => {
                        if let Some(ch) = dec.channels() {
                            black_box(cal.convert(&p, ch));
                        }
                        black_box(clock.unwrap_ticks(p.timestamp_ticks));
                        packets += 1;
                    }
                    other => {
                        black_box(other);
                    }
                }
            }
        };
        // The decoder matches replies to commands in order. Mostly all are
        // pending from the start; a quarter of the inputs have them sent
        // one by one as the last is answered (sometimes early: a retry).
        // Then reads of any size.
        let mut rng = SplitMix64::new(h);
        if h & 6 != 0 {
            for cmd in &script {
                dec.expect(cmd);
            }
            next_cmd = script.len();
        }
        let mut rest = input;
        while !rest.is_empty() {
            let setting_up = next_cmd < script.len();
            if setting_up && (dec.pending().next().is_none() || rng.one_in(8)) {
                dec.expect(&script[next_cmd]);
                next_cmd += 1;
            }
            // One byte at a time while setting up, so that each command is
            // sent before its reply is read.
            let n = if setting_up {
                1
            } else {
                match rng.below(4) {
                    0 => 1,
                    1 => 1 + rng.below(8),
                    2 => 1 + rng.below(200),
                    _ => rest.len(),
                }
            }
            .min(rest.len());
            let (c, tail) = rest.split_at(n);
            rest = tail;
            let ev = dec.push(c);
            on_events(&dec, ev);
        }
        let ev = dec.flush();
        on_events(&dec, ev);
        black_box(dec.stats().errors());
        accepted(packets > 0)
    }

    pub fn shimmer_device(_: &Path, input: &[u8]) -> Outcome {
        use crate::protocol::shimmer::{DeviceConfig, DeviceDecoder};
        let mut dec = DeviceDecoder::new();
        let mut dc = DeviceConfig::default();
        let mut n = 0u64;
        chunked(input, |c| {
            for cmd in dec.push(c) {
                dc.apply(&cmd);
                black_box(dc.reply(&cmd));
                n += 1;
            }
        });
        dec.flush();
        black_box(dec.stats());
        accepted(n > 0)
    }

    pub fn shimmer_calibration(_: &Path, input: &[u8]) -> Outcome {
        use crate::protocol::shimmer::{DeviceCalibration, SensorRanges};
        let text = String::from_utf8_lossy(input);
        match DeviceCalibration::parse(&text) {
            Ok(dc) => {
                // What the program writes, it reads back to the same text
                // (the writer blanks control characters in the device name,
                // so the value itself may differ).
                let text = dc.to_text();
                match DeviceCalibration::parse(&text) {
                    Ok(again) => assert!(
                        again.to_text() == text,
                        "calibration text changes when read and written again"
                    ),
                    Err(e) => panic!("calibration text the program wrote does not read: {e}"),
                }
                black_box(dc.select(&SensorRanges::from_config_bytes(&[0xFF; 4])));
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn daq_csv(dir: &Path, input: &[u8]) -> Outcome {
        use crate::run::layout::DAQ_FILE;
        use crate::run::store::DaqTable;
        let p = as_file(dir, DAQ_FILE, input);
        match DaqTable::read(&p, fnv1a(input) & 1 == 1) {
            Ok(t) => {
                black_box(t.len());
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn signals_csv(dir: &Path, input: &[u8]) -> Outcome {
        use crate::run::layout::SIGNALS_FILE;
        use crate::run::store::Signals;
        let p = as_file(dir, SIGNALS_FILE, input);
        match Signals::read(&p) {
            Ok(s) => {
                black_box(s.t_s.len());
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn video_frames_csv(dir: &Path, input: &[u8]) -> Outcome {
        let p = as_file(dir, crate::run::layout::VIDEO_FRAMES_FILE, input);
        match crate::run::store::read_video_frames(&p, fnv1a(input) & 1 == 1) {
            Ok(f) => {
                black_box(f.len());
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn imu_angles_csv(dir: &Path, input: &[u8]) -> Outcome {
        let p = as_file(dir, crate::run::imu::IMU_ANGLES_FILE, input);
        accepted(black_box(crate::ui::rundata::read_imu_angles(&p)).is_some())
    }

    pub fn imu_json(dir: &Path, input: &[u8]) -> Outcome {
        as_file(dir, crate::run::imu::IMU_SUMMARY_FILE, input);
        let ok = crate::run::imu::ImuSummary::load(dir).is_ok();
        black_box(crate::run::imu::inspect_lines(dir));
        accepted(ok)
    }

    pub fn run_json(dir: &Path, input: &[u8]) -> Outcome {
        use crate::run::layout::RUN_FILE;
        use crate::run::store::RunMeta;
        as_file(dir, RUN_FILE, input);
        match RunMeta::load(dir) {
            Ok(m) => {
                black_box(serde_json::to_vec(&m).map(|v| v.len()).ok());
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn calibration_json(dir: &Path, input: &[u8]) -> Outcome {
        use crate::acquisition::units::ForceCalibration;
        let p = as_file(dir, "calib_fuzz.json", input);
        match ForceCalibration::load(&p) {
            Ok(c) => {
                for k in 0..3 {
                    black_box(c.force_n(k, 1000.0, None));
                }
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn results_json(dir: &Path, input: &[u8]) -> Outcome {
        use crate::run::results::{RESULTS_FILE, Results};
        as_file(dir, RESULTS_FILE, input);
        match Results::read(dir) {
            Ok(r) => {
                // The solver rewrites what it read (labels, settings kept):
                // that text must read again.
                let text = r.to_json_pretty();
                if let Err(e) = Results::from_slice(text.as_bytes(), "rewritten") {
                    panic!("results.json read but its rewrite does not: {e}");
                }
                black_box(r.verdict());
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }

    pub fn avi(dir: &Path, input: &[u8]) -> Outcome {
        use crate::video::avi::AviReader;
        let p = as_file(dir, crate::run::layout::VIDEO_FILE, input);
        match AviReader::open(&p) {
            Ok(mut r) => {
                let n = r.frame_count().min(64);
                for k in 0..n {
                    let _ = black_box(r.read_jpeg(k));
                }
                if n > 0 {
                    let _ = black_box(r.decode(0));
                }
                Outcome::Accepted
            }
            Err(e) => {
                black_box(e.to_string());
                Outcome::Rejected
            }
        }
    }
}
