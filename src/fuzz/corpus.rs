//! Seed corpora: what the project itself writes.

use super::*;

// ---------------------------------------------------------------------------
// Seed corpora: what the project itself writes
// ---------------------------------------------------------------------------

pub(super) mod seeds {
    use std::path::Path;

    type Corpus = Result<Vec<Vec<u8>>, String>;

    fn read(p: &Path) -> Result<Vec<u8>, String> {
        std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))
    }

    fn err(e: impl std::fmt::Display) -> String {
        e.to_string()
    }

    /// A cut-short copy (a crash mid-write) of each seed, too.
    fn with_cut_copies(mut v: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let cut: Vec<Vec<u8>> = v.iter().map(|s| s[..s.len() * 2 / 3].to_vec()).collect();
        v.extend(cut);
        v
    }

    /// The DAQ box's side of a session: ident, acks, an event, 40 samples
    /// of a virtual swimmer, through the device core and frame encoder.
    pub fn daq_device_stream(_: &Path) -> Corpus {
        use crate::protocol::daq::{Command, DeviceMessage, MAX_FRAME, RawFrame};
        use crate::protocol::daq_device::{DeviceCore, Inputs};
        use crate::sim::swimmer::{SwimmerParams, VirtualSwimmer};
        let sw = VirtualSwimmer::new(SwimmerParams::default());
        let mut out = Vec::new();
        for analog in [8u8, 2, 0] {
            let mut core = DeviceCore::new(4242, [1, 2, 3], "poolside-sim", 24);
            let mut b = [0u8; MAX_FRAME];
            let mut s = Vec::new();
            let mut put = |m: DeviceMessage, s: &mut Vec<u8>| {
                let n = m.to_frame().encode(&mut b);
                s.extend_from_slice(&b[..n]);
            };
            for cmd in [
                Command::Identify,
                Command::SetRate { rate_hz: 1000 },
                Command::SetAnalog { channels: analog },
                Command::Start,
            ] {
                let reply = core.on_frame(&cmd.to_frame());
                put(reply, &mut s);
            }
            for k in 0..40u32 {
                let t = k as f64 * 1e-3;
                let inputs = Inputs {
                    encoder: (sw.distance_m(t) / 0.3142 * 1000.0) as i32,
                    force: [120_000 + 800 * k as i32, -5_000, 8_388_607 - k as i32],
                    led_sense: k % 10 < 5,
                    analog: [100, -100, 2000, -2000, 0, 1, i16::MAX, i16::MIN],
                };
                if let Some(smp) = core.sample(k * 1000, &inputs) {
                    put(DeviceMessage::Sample(smp), &mut s);
                }
                if k == 20 {
                    put(
                        DeviceMessage::Event {
                            code: crate::protocol::daq::event::LED_BUTTON,
                            value: 1,
                        },
                        &mut s,
                    );
                }
            }
            let reply = core.on_frame(&RawFrame::new(crate::protocol::daq::kind::STOP, &[]));
            put(reply, &mut s);
            out.push(s);
        }
        Ok(out)
    }

    /// The host's side: every command the reader sends, framed.
    pub fn daq_host_commands(_: &Path) -> Corpus {
        use crate::protocol::daq::{Command, MAX_FRAME};
        let mut b = [0u8; MAX_FRAME];
        let mut s = Vec::new();
        for cmd in [
            Command::Identify,
            Command::SetRate { rate_hz: 1000 },
            Command::SetAnalog { channels: 8 },
            Command::SetLed { on: true },
            Command::Start,
            Command::Ping,
            Command::SetLed { on: false },
            Command::Stop,
        ] {
            let n = cmd.to_frame().encode(&mut b);
            s.extend_from_slice(&b[..n]);
        }
        Ok(vec![s])
    }

    /// The Shimmer3's side of the reader's set-up and 0.1 s of streaming
    /// (the simulated sensor's physics and counts), in both wire formats.
    pub fn shimmer_device_stream(_: &Path) -> Corpus {
        use crate::body::ImuSegment;
        use crate::protocol::shimmer::DeviceConfig;
        use crate::sim::shimmer::{ShimmerSimConfig, simulate_offline};
        let mut out = Vec::new();
        for (seg, big_endian) in [(ImuSegment::Shank, false), (ImuSegment::Thigh, true)] {
            let cfg = ShimmerSimConfig {
                mag_big_endian: big_endian,
                ..ShimmerSimConfig::for_segment(seg, 3)
            };
            let mut dc: DeviceConfig = cfg.device_config();
            let mut s = Vec::new();
            let script = super::run::shimmer_script();
            for cmd in &script[..7] {
                dc.apply(cmd);
                s.extend(dc.reply(cmd));
            }
            let samples = simulate_offline(&cfg, &dc.channels, 512.0, 0.06);
            for (i, (ticks, _, raw)) in samples.iter().enumerate() {
                s.extend(dc.encode_data_packet(*ticks as u32, raw).map_err(err)?);
                if i == 10 {
                    s.extend(dc.unsolicited_status());
                }
            }
            dc.apply(&script[7]);
            s.extend(dc.reply(&script[7]));
            out.push(s);
        }
        Ok(out)
    }

    pub fn shimmer_host_commands(_: &Path) -> Corpus {
        let mut s = Vec::new();
        for cmd in super::run::shimmer_script() {
            s.extend(cmd.encode());
        }
        s.extend(crate::protocol::shimmer::HostCommand::GetStatus.encode());
        s.extend(crate::protocol::shimmer::HostCommand::Dummy.encode());
        Ok(vec![s])
    }

    pub fn shimmer_calibration(_: &Path) -> Corpus {
        use crate::protocol::shimmer::{CalSection, DeviceCalibration, LnAccelChip};
        let mut out = vec![DeviceCalibration::default().to_text().into_bytes()];
        let mut dc = DeviceCalibration {
            device: Some("Shimmer3-5E2A".into()),
            ..Default::default()
        };
        for (k, sec) in CalSection::all().enumerate() {
            let mut c = sec.default_calibration(LnAccelChip::Kxtc92050);
            c.offset[k % 3] += 12.5;
            c.alignment[0][1] = 0.01 * k as f64;
            dc.overrides.insert(sec, c);
        }
        out.push(dc.to_text().into_bytes());
        Ok(out)
    }

    fn daq_sample(k: u32, n_analog: u8) -> crate::acquisition::daq::DaqSample {
        crate::acquisition::daq::DaqSample {
            seq: 1000 + k,
            device_s: 12.0 + k as f64 * 1e-3,
            arrival_s: 0.5 + k as f64 * 1e-3 + 2e-4,
            t_s: 0.5 + k as f64 * 1e-3,
            encoder: 3000 + 2 * k as i32,
            force_counts: [120_000 + k as i32, -5000, 8_388_607],
            led: k % 8 < 4,
            n_analog,
            analog: [5, -6, 700, -32768, 32767, 0, 1, 2],
            line_m: 0.9426 + k as f64 * 6.284e-4,
            force_n: [150.0 + k as f64 * 0.01, -6.25, 10485.75],
            flags: 0,
        }
    }

    pub fn daq_csv(dir: &Path) -> Corpus {
        use crate::run::layout::DAQ_HEADER;
        use crate::run::store::{StreamWriter, daq_row};
        let mut out = Vec::new();
        for n_analog in [8u8, 0] {
            let p = dir.join(format!("daq-{n_analog}.csv"));
            let mut w = StreamWriter::create(&p, DAQ_HEADER).map_err(err)?;
            for k in 0..16 {
                w.row(&daq_row(&daq_sample(k, n_analog))).map_err(err)?;
            }
            w.finish().map_err(err)?;
            out.push(read(&p)?);
        }
        Ok(with_cut_copies(out))
    }

    pub fn signals_csv(dir: &Path) -> Corpus {
        use crate::run::store::Signals;
        let n = 16;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.001).collect();
        let s = Signals {
            line_m: t.iter().map(|t| 0.9 + 1.8 * t).collect(),
            distance_m: t.iter().map(|t| 1.8 * t).collect(),
            velocity_m_s: t.iter().map(|t| 1.8 + 0.2 * (20.0 * t).sin()).collect(),
            force_n: [
                t.iter().map(|t| 40.0 + t).collect(),
                t.iter().map(|t| -2.0 * t).collect(),
                vec![0.0; n],
            ],
            force_total_n: t.iter().map(|t| 40.0 - t).collect(),
            led: (0..n).map(|k| k % 4 < 2).collect(),
            t_s: t,
        };
        let p = dir.join("signals.csv");
        s.write(&p).map_err(err)?;
        Ok(with_cut_copies(vec![read(&p)?]))
    }

    pub fn video_frames_csv(dir: &Path) -> Corpus {
        use crate::run::layout::VIDEO_FRAMES_HEADER;
        use crate::run::store::StreamWriter;
        let p = dir.join("video_frames.csv");
        let mut w = StreamWriter::create(&p, VIDEO_FRAMES_HEADER).map_err(err)?;
        for n in 0..16u64 {
            // The recorder's row: frame, camera index, t_s.
            let index = n + n / 5;
            w.row(&format!("{n},{index},{:.6}", 0.52 + n as f64 * 0.02))
                .map_err(err)?;
        }
        w.finish().map_err(err)?;
        Ok(with_cut_copies(vec![read(&p)?]))
    }

    pub fn imu_angles_csv(_: &Path) -> Corpus {
        use crate::model::imu_angles::ImuAngles;
        let n = 16;
        let t: Vec<f64> = (0..n).map(|k| 10.0 + k as f64 * 0.005).collect();
        let f =
            |a: f64, b: f64| -> Vec<f64> { t.iter().map(|t| a + b * (8.0 * t).sin()).collect() };
        let mut hip = f(0.1, 0.3);
        hip[3] = f64::NAN;
        let a = ImuAngles {
            knee: f(0.5, 0.6),
            hip,
            pelvis_thorax: f(0.0, 0.1),
            pelvic_pitch: vec![f64::NAN; n],
            shank: f(1.0, 0.4),
            thigh: f(1.2, 0.3),
            pelvis: f(1.5, 0.1),
            trunk: f(1.6, 0.05),
            t_s: t,
        };
        Ok(with_cut_copies(vec![a.to_csv().into_bytes()]))
    }

    pub fn imu_json(dir: &Path) -> Corpus {
        use crate::acquisition::serial_reader::Outage;
        use crate::acquisition::shimmer::ImuReaderStats;
        use crate::body::ImuSegment;
        use crate::clock::ClockFit;
        use crate::run::imu::{
            IMU_SCHEMA, IMU_VERSION, ImuAnglesInfo, ImuSensorSummary, ImuSummary,
        };
        let mut fit = ClockFit::new();
        for k in 0..50 {
            let d = 100.0 + k as f64 / 512.0;
            fit.add(d, d - 99.5 + 1e-3 * (k % 3) as f64);
        }
        let reader = ImuReaderStats {
            segment: Some(ImuSegment::Shank),
            port: "/dev/rfcomm0".into(),
            packets: 50,
            lost_packets: 2,
            disconnects: vec![Outage {
                at_s: 3.5,
                reason: "no data for 1 s".into(),
                reconnected_at_s: Some(5.0),
            }],
            clock_fits: fit.report().into_iter().collect(),
            first_t_s: Some(0.5),
            last_t_s: Some(0.6),
            ..Default::default()
        };
        let s = ImuSummary {
            schema: IMU_SCHEMA.into(),
            schema_version: IMU_VERSION,
            sensors: vec![ImuSensorSummary {
                segment: ImuSegment::Shank,
                file: "imu_shank.csv".into(),
                samples: 50,
                measured_rate_hz: Some(511.98),
                refit: fit.report(),
                reader,
            }],
            calibration: None,
            angles: Some(ImuAnglesInfo {
                file: "imu_angles.csv".into(),
                samples: 20,
                rate_hz: 200.0,
                first_t_s: Some(0.5),
                last_t_s: Some(0.6),
            }),
            angles_error: None,
            events: vec!["shank: connected".into()],
            write_errors: Vec::new(),
        };
        let p = dir.join(crate::run::imu::IMU_SUMMARY_FILE);
        crate::files::write_json_atomic(&p, &s).map_err(err)?;
        Ok(vec![read(&p)?])
    }

    pub fn run_json(dir: &Path) -> Corpus {
        use crate::run::store::{
            CalibrationRef, DaqRunInfo, MeanWindow, RunMeta, RunStatus, RunSummary, StreamCut,
            SyncCheck, VideoInfo,
        };
        let m = RunMeta {
            run_id: "2026-December-18_Athlete_A1_007".into(),
            number: 7,
            session: "2026-12-18_pool".into(),
            athlete_id: "A1".into(),
            description: "dolphin kick, 1.8 m/s tow".into(),
            tow_speed_m_s: Some(1.8),
            status: RunStatus::Complete,
            session_epoch_wall: "2026-12-18T10:00:00Z".into(),
            created_wall: "2026-12-18T10:05:00Z".into(),
            started_s: 300.0,
            stopped_s: Some(310.0),
            duration_s: 10.0,
            simulated: true,
            simulation: Some(serde_json::json!({"technique": "t1", "seed": 1})),
            calibration: CalibrationRef {
                id: "calib_20261218_100000".into(),
                source: "calibration/calib_20261218_100000.json".into(),
                nominal: false,
            },
            zero_counts: Some([120.5, -3.0, 7.25]),
            daq: Some(DaqRunInfo {
                port: "/dev/ttyACM0".into(),
                reel_circumference_m: 0.3142,
                samples: 10_000,
                first_t_s: Some(300.001),
                last_t_s: Some(310.0),
                measured_rate_hz: Some(999.98),
                cut: Some(StreamCut {
                    at_s: 8.5,
                    reason: "no data for 0.5 s".into(),
                    reconnected_at_s: Some(9.0),
                }),
                reader: Default::default(),
                ..Default::default()
            }),
            summary: RunSummary {
                mean_velocity_m_s: Some(1.8),
                sd_velocity_m_s: Some(0.12),
                max_velocity_m_s: Some(2.1),
                min_velocity_m_s: Some(1.5),
                distance_m: Some(18.0),
                mean_force_n: Some(40.0),
                sd_force_n: Some(4.0),
                led_edges: 6,
            },
            mean_window: Some(MeanWindow {
                from_s: 2.0,
                to_s: 8.0,
                mean_velocity_m_s: Some(1.81),
                sd_velocity_m_s: None,
                mean_force_n: Some(39.5),
                sd_force_n: None,
                velocity_peaks: 4,
                velocity_troughs: 4,
            }),
            sync: SyncCheck {
                verified: true,
                reason: "6 LED edges matched".into(),
                offset_mean_ms: Some(37.2),
                offset_sd_ms: Some(0.5),
                edges_used: 6,
            },
            video: Some(VideoInfo {
                file: "video.avi".into(),
                frames_file: "video_frames.csv".into(),
                frames: 500,
                width: 640,
                height: 480,
                fps_nominal: 50.0,
                fps_measured: Some(49.99),
                dropped: 1,
                source: "synthetic".into(),
                format: "MJPEG".into(),
                latency_calibration_ms: Some(37.0),
                repaired: false,
                failed: None,
                led_roi: Some([10, 20, 8, 8]),
                led_correlation: Some(0.98),
                led_pairs: vec![(1.0, 0.963, true), (2.0, 1.962, false)],
                ..Default::default()
            }),
            recovery: None,
            cut: None,
            warnings: vec!["IMU thigh: no data".into()],
            ..Default::default()
        };
        m.save(dir).map_err(err)?;
        let full = read(&dir.join(crate::run::layout::RUN_FILE))?;
        RunMeta::default().save(dir).map_err(err)?;
        let empty = read(&dir.join(crate::run::layout::RUN_FILE))?;
        Ok(vec![full, empty])
    }

    pub fn calibration_json(dir: &Path) -> Corpus {
        use crate::acquisition::units::{ForceCalibration, Verification};
        let p = dir.join("calib_a.json");
        ForceCalibration::nominal().save(&p).map_err(err)?;
        let mut c = ForceCalibration::nominal();
        c.id = "calib_20261218_100000".into();
        c.nominal = false;
        c.mass_kg = 5.0;
        for (k, b) in c.blocks.iter_mut().enumerate() {
            b.offset_counts = 1200.0 + k as f64;
            b.gain_counts_per_n = 812.5 - k as f64;
            b.samples = 2000;
        }
        c.verification = Some(Verification::check(49.1, 5.0, 9.80665));
        let q = dir.join("calib_b.json");
        c.save(&q).map_err(err)?;
        Ok(vec![read(&p)?, read(&q)?])
    }

    pub fn results_json(dir: &Path) -> Corpus {
        use crate::model::quality::{Check, Quality, Verdict};
        use crate::run::results::{KickRow, Results, SegmentRow};
        let checks = vec![
            Check::new(
                "kick_count",
                "kicks solved",
                Some(4.0),
                "",
                [Some(3.0), None],
                [Some(1.0), None],
                Verdict::Invalid,
                "one kick says little",
            ),
            Check::new(
                "root_residual",
                "root residual rms",
                Some(f64::INFINITY),
                "N",
                [None, Some(20.0)],
                [None, Some(60.0)],
                Verdict::Questionable,
                "the body's motion must balance",
            ),
            Check::flag(
                "sync",
                "video sync",
                false,
                Verdict::Questionable,
                "sync not verified",
                "frames must match the DAQ clock",
            ),
        ];
        let r = Results {
            quality: Quality::from_checks(checks),
            notes: vec!["fuzz seed".into()],
            kinematics_source: "tracking".into(),
            height_m: Some(1.8),
            mass_kg: Some(75.0),
            px_per_m: Some(310.5),
            frames: 500,
            frames_solved: [10, 480],
            mean_thrust_n: Some(40.5),
            kick_count: 2,
            kicks: vec![
                KickRow {
                    index: 0,
                    start_s: 1.0,
                    end_s: 1.5,
                    duration_s: 0.5,
                    frequency_hz: Some(2.0),
                    mean_thrust_n: Some(41.0),
                    positive_thrust_peaks: 2,
                    largest_peak_in_knee_extension: Some(true),
                    ..Default::default()
                },
                KickRow {
                    index: 1,
                    start_s: 1.5,
                    end_s: 2.0,
                    duration_s: 0.5,
                    ..Default::default()
                },
            ],
            segments: vec![SegmentRow {
                name: "foot".into(),
                mean_thrust_n: Some(30.0),
                thrust_share: Some(0.74),
            }],
            segment_lengths_m: [("foot".to_string(), 0.26), ("shank".to_string(), 0.43)]
                .into_iter()
                .collect(),
            timings_s: [("solve".to_string(), 0.4)].into_iter().collect(),
            extra: [(
                "label".to_string(),
                serde_json::json!({"by": "fuzz", "kicks": [1, 2]}),
            )]
            .into_iter()
            .collect(),
            ..Default::default()
        };
        let p = dir.join(crate::run::results::RESULTS_FILE);
        crate::files::write_atomic(&p, r.to_json_pretty().as_bytes()).map_err(err)?;
        Ok(vec![read(&p)?])
    }

    /// Three 16×16 frames from the AVI writer, finished (with its index)
    /// and cut short (no index, as a crash leaves it).
    pub fn avi(dir: &Path) -> Corpus {
        use crate::protocol::image::RgbImage;
        use crate::video::avi::AviWriter;
        let frame = |k: usize| {
            let mut img = RgbImage::new(16, 16);
            for x in 0..16 {
                img.set(x, k % 16, [255, 255, 255]);
            }
            img.encode_jpeg(60).map_err(err)
        };
        let p = dir.join("whole.avi");
        let mut w = AviWriter::create(&p, 16, 16, 50, 1).map_err(err)?;
        for k in 0..3 {
            w.push(&frame(k)?).map_err(err)?;
        }
        w.finish().map_err(err)?;
        let q = dir.join("cut.avi");
        let mut w = AviWriter::create(&q, 16, 16, 25, 1).map_err(err)?;
        for k in 0..3 {
            w.push(&frame(k)?).map_err(err)?;
        }
        w.flush().map_err(err)?;
        drop(w);
        Ok(vec![read(&p)?, read(&q)?])
    }
}
