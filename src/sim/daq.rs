//! The DAQ box simulator: serves the real wire protocol over a
//! pseudo-terminal, running the firmware's own [`DeviceCore`], with the tow
//! line, force blocks and LED driven by the virtual swimmer and a small
//! physical world (hung weights, tow force) that tests and the CLI control.

use super::faults::{Cable, corrupt_bytes, write_queued};
use super::pty::SimPort;
use super::swimmer::{SwimmerParams, VirtualSwimmer};
use crate::protocol::daq::{ENCODER_COUNTS_PER_REV, FrameDecoder, MAX_ANALOG, MAX_FRAME};
use crate::protocol::daq_device::{DeviceCore, Inputs};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::io::Read;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub const STANDARD_GRAVITY: f64 = 9.81;

/// Everything about the simulated box and its faults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct DaqSimConfig {
    pub swimmer: SwimmerParams,
    /// The device clock reads this many seconds at the simulator's start.
    pub clock_offset_s: f64,
    /// Device clock rate error, parts per million (positive: runs fast).
    pub drift_ppm: f64,
    /// Tow-line reel circumference (a calibration value on the host).
    pub reel_circumference_m: f64,
    /// Line already unspooled at the start.
    pub initial_line_m: f64,
    /// True LVDT gains, ADC counts per newton, per block.
    pub force_gain_counts_per_n: [f64; 3],
    pub force_offset_counts: [f64; 3],
    pub force_noise_counts: f64,
    /// Share of the rig's load that each block carries.
    pub rig_share: [f64; 3],
    /// Probability that a byte is corrupted on the line.
    pub corrupt_byte_rate: f64,
    /// Probability that a whole frame is lost on the line.
    pub drop_frame_rate: f64,
    pub disconnect_after_s: Option<f64>,
    /// Seconds after a disconnect at which the port comes back.
    pub reconnect_after_s: Option<f64>,
    /// Stable symlink to the current pty (needed to reconnect).
    pub link: Option<PathBuf>,
    pub serial: u32,
    /// Lies told with a valid CRC (issue 13): bad timestamps, counts,
    /// sequence numbers.
    pub content_faults: Vec<ContentFault>,
}

/// What a [`ContentFault`] falsifies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContentFaultKind {
    /// The device timestamp, shifted by `value` seconds.
    Timestamp,
    /// Force block 1 reads `value` counts.
    Force,
    /// The encoder count, shifted by `value` counts.
    Encoder,
    /// The frame number, shifted by `value`.
    Sequence,
}

/// A lie in the samples from simulator time `at_s` on, for `samples`
/// samples (0: every sample from then on, a lasting shift). The frames keep
/// valid CRCs: only the contents are wrong.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContentFault {
    pub kind: ContentFaultKind,
    pub at_s: f64,
    pub value: f64,
    pub samples: u32,
}

impl ContentFault {
    /// `KIND@AT_S=VALUE[xN]`, e.g. `timestamp@3=-0.5x1` (one sample 0.5 s
    /// back), `timestamp@3=+1000` (a lasting jump), `force@3=2147483647x5`,
    /// `encoder@4=+2000000000`, `sequence@4=+2000000000x1`.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "content fault '{spec}': expected KIND@AT_S=VALUE[xN] with KIND timestamp, force, encoder or sequence (e.g. timestamp@3=-0.5x1)"
            )
        };
        let (kind, rest) = spec.split_once('@').ok_or_else(bad)?;
        let kind = match kind {
            "timestamp" => ContentFaultKind::Timestamp,
            "force" => ContentFaultKind::Force,
            "encoder" => ContentFaultKind::Encoder,
            "sequence" => ContentFaultKind::Sequence,
            _ => return Err(bad()),
        };
        let (at, rest) = rest.split_once('=').ok_or_else(bad)?;
        let (value, n) = match rest.split_once('x') {
            Some((v, n)) => (v, n.parse::<u32>().map_err(|_| bad())?),
            None => (rest, 0),
        };
        let at_s: f64 = at.parse().map_err(|_| bad())?;
        let value: f64 = value.parse().map_err(|_| bad())?;
        if !(at_s.is_finite() && (0.0..=1e6).contains(&at_s) && value.is_finite())
            || value.abs() > 4.3e9
        {
            return Err(format!(
                "content fault '{spec}': the time must be 0 to 1e6 s and the value within ±4.3e9"
            ));
        }
        Ok(Self {
            kind,
            at_s,
            value,
            samples: n,
        })
    }

    /// Applies the lie to a sample; true if it changed anything.
    fn apply(&self, s: &mut crate::protocol::daq::Sample) -> bool {
        let before = *s;
        match self.kind {
            ContentFaultKind::Timestamp => {
                s.t_us = (i64::from(s.t_us) + (self.value * 1e6).round() as i64) as u32;
            }
            ContentFaultKind::Force => s.force[0] = self.value as i32,
            ContentFaultKind::Encoder => {
                s.encoder = (i64::from(s.encoder) + self.value as i64) as i32;
            }
            ContentFaultKind::Sequence => {
                s.seq = (i64::from(s.seq) + self.value as i64) as u32;
            }
        }
        *s != before
    }
}

impl Default for DaqSimConfig {
    fn default() -> Self {
        Self {
            swimmer: SwimmerParams::default(),
            clock_offset_s: 3.7,
            drift_ppm: 40.0,
            reel_circumference_m: 0.3142,
            initial_line_m: 1.5,
            force_gain_counts_per_n: [812.4, 787.9, 803.1],
            force_offset_counts: [10_230.0, -4_410.0, 2_205.0],
            force_noise_counts: 40.0,
            rig_share: [0.45, 0.30, 0.25],
            corrupt_byte_rate: 0.0,
            drop_frame_rate: 0.0,
            disconnect_after_s: None,
            reconnect_after_s: None,
            link: None,
            serial: 0x5001,
            content_faults: Vec::new(),
        }
    }
}

/// The physical world around the box.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct World {
    /// Mass hung directly on each block, kg.
    pub hung_kg: [f64; 3],
    /// Mass hung on the tow rig, shared between the blocks, kg.
    pub rig_kg: f64,
    /// Mean tow force for an over-speed run, newtons.
    pub tow_force_n: f64,
    /// The operator pressed the LED button on the box.
    pub led_button: bool,
}

/// The LED's physical state over time, in simulator time: the DAQ's sense
/// line and the synthetic camera both read it.
#[derive(Debug, Default)]
pub struct LedLine {
    edges: Mutex<Vec<(f64, bool)>>,
}

impl LedLine {
    pub fn set(&self, t_s: f64, on: bool) {
        let mut e = self.edges.lock().unwrap_or_else(|e| e.into_inner());
        if e.last().map(|x| x.1).unwrap_or(false) != on {
            e.push((t_s, on));
        }
    }

    pub fn is_on(&self, t_s: f64) -> bool {
        let e = self.edges.lock().unwrap_or_else(|e| e.into_inner());
        let i = e.partition_point(|x| x.0 <= t_s);
        i > 0 && e[i - 1].1
    }

    /// Fraction of `[a, b]` during which the LED was lit.
    pub fn lit_fraction(&self, a: f64, b: f64) -> f64 {
        let e = self.edges.lock().unwrap_or_else(|e| e.into_inner());
        let i = e.partition_point(|x| x.0 <= a);
        let mut state = i > 0 && e[i - 1].1;
        let (mut t, mut lit) = (a, 0.0);
        for &(te, on) in &e[i..] {
            if te >= b {
                break;
            }
            if state {
                lit += te - t;
            }
            (t, state) = (te, on);
        }
        if state {
            lit += b - t;
        }
        lit / (b - a).max(1e-12)
    }

    pub fn edges(&self) -> Vec<(f64, bool)> {
        self.edges.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// The simulator's own account of what it did, for tests to compare with.
#[derive(Debug, Clone, Default)]
pub struct SimRecord {
    pub frames_generated: u64,
    pub frames_sent_clean: u64,
    pub dropped: BTreeSet<u32>,
    pub corrupted: BTreeSet<u32>,
    pub first_seq: Option<u32>,
    pub last_seq: Option<u32>,
    /// Simulator times (s since start) at which the link went down / came back.
    pub disconnects: Vec<(f64, Option<f64>)>,
    pub led_edges_s: Vec<(f64, bool)>,
    /// Bytes thrown away because the host stopped reading.
    pub overflow_bytes: u64,
    /// Frame numbers (as generated, before any lie) of samples a content
    /// fault changed.
    pub lied: BTreeSet<u32>,
}

/// Bytes the box buffers for a host that is not reading.
const OUT_QUEUE_LIMIT: usize = 4 << 20;

/// A running simulator.
pub struct DaqSimulator {
    pub config: DaqSimConfig,
    host_path: PathBuf,
    world: Arc<Mutex<World>>,
    record: Arc<Mutex<SimRecord>>,
    led: Arc<LedLine>,
    stop: Arc<AtomicBool>,
    start: Instant,
    thread: Option<JoinHandle<()>>,
}

impl DaqSimulator {
    /// Starts the simulator thread on a new pty.
    pub fn spawn(config: DaqSimConfig) -> std::io::Result<Self> {
        let port = SimPort::open(config.link.as_deref())?;
        let host_path = port.host_path().to_path_buf();
        let world = Arc::new(Mutex::new(World::default()));
        let record = Arc::new(Mutex::new(SimRecord::default()));
        let stop = Arc::new(AtomicBool::new(false));
        // The swimmer first (a forward one simulates and calibrates its drag,
        // 1–2 s): the box's clock, and its scheduled faults, start after.
        let swimmer = VirtualSwimmer::new(config.swimmer.clone());
        let start = Instant::now();
        let led = Arc::new(LedLine::default());
        let mut engine = Engine::new(
            config.clone(),
            swimmer,
            start,
            world.clone(),
            record.clone(),
            led.clone(),
        );
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name("sim-daq".into())
            .spawn(move || engine.run(port, &stop2))?;
        Ok(Self {
            config,
            host_path,
            world,
            record,
            led,
            stop,
            start,
            thread: Some(thread),
        })
    }

    /// The LED as the world sees it (for the synthetic camera).
    pub fn led_line(&self) -> Arc<LedLine> {
        self.led.clone()
    }

    /// The path a host opens (the link if one was asked for).
    pub fn path(&self) -> &std::path::Path {
        &self.host_path
    }

    pub fn world(&self) -> std::sync::MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn record(&self) -> SimRecord {
        self.record
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The instant the swimmer's time is zero.
    pub fn start_instant(&self) -> Instant {
        self.start
    }

    /// Swimmer time of a device timestamp (the inverse of the device clock).
    pub fn swimmer_time_of_device_s(&self, device_s: f64) -> f64 {
        (device_s - self.config.clock_offset_s) / (1.0 + self.config.drift_ppm * 1e-6)
    }

    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for DaqSimulator {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Engine {
    cfg: DaqSimConfig,
    start: Instant,
    swimmer: VirtualSwimmer,
    core: DeviceCore,
    world: Arc<Mutex<World>>,
    record: Arc<Mutex<SimRecord>>,
    noise: Rng,
    faults: Rng,
    /// Device microseconds of the next sample (64-bit; the wire wraps).
    next_sample_us: Option<u64>,
    led: Arc<LedLine>,
    led_state: bool,
    /// Samples each content fault has changed so far.
    lies_told: Vec<u32>,
}

impl Engine {
    fn new(
        cfg: DaqSimConfig,
        swimmer: VirtualSwimmer,
        start: Instant,
        world: Arc<Mutex<World>>,
        record: Arc<Mutex<SimRecord>>,
        led: Arc<LedLine>,
    ) -> Self {
        let rng = Rng::new(cfg.swimmer.seed).fork(0xDA9);
        let cfg_faults = cfg.content_faults.len();
        Self {
            swimmer,
            core: DeviceCore::new(cfg.serial, [1, 0, 0], "poolside-sim", 24),
            noise: rng.fork(1),
            faults: rng.fork(2),
            cfg,
            start,
            world,
            record,
            next_sample_us: None,
            led,
            led_state: false,
            lies_told: vec![0; cfg_faults],
        }
    }

    fn device_us_at(&self, t_s: f64) -> f64 {
        (self.cfg.clock_offset_s + t_s * (1.0 + self.cfg.drift_ppm * 1e-6)) * 1e6
    }

    fn true_time_of_device_us(&self, us: u64) -> f64 {
        (us as f64 * 1e-6 - self.cfg.clock_offset_s) / (1.0 + self.cfg.drift_ppm * 1e-6)
    }

    fn inputs_at(&mut self, t_s: f64, world: &World) -> Inputs {
        let line_m = self.cfg.initial_line_m + self.swimmer.distance_m(t_s);
        let encoder =
            (line_m / self.cfg.reel_circumference_m * ENCODER_COUNTS_PER_REV as f64).floor() as i32;
        // Over-speed: the rig pulls harder when the swimmer slows within a kick.
        let v = self.swimmer.velocity_m_s(t_s);
        let tow = if world.tow_force_n != 0.0 {
            world.tow_force_n * (1.0 - 2.0 * (v - self.cfg.swimmer.mean_velocity_m_s))
        } else {
            0.0
        };
        let rig_n = world.rig_kg * STANDARD_GRAVITY + tow;
        let mut force = [0i32; 3];
        for (k, f) in force.iter_mut().enumerate() {
            let load_n = world.hung_kg[k] * STANDARD_GRAVITY + self.cfg.rig_share[k] * rig_n;
            let counts = self.cfg.force_offset_counts[k]
                + self.cfg.force_gain_counts_per_n[k] * load_n
                + self.cfg.force_noise_counts * self.noise.normal();
            *f = counts.round().clamp(-8_388_608.0, 8_388_607.0) as i32;
        }
        let mut analog = [0i16; MAX_ANALOG];
        for (i, a) in analog.iter_mut().enumerate() {
            let w = 2.0 * std::f64::consts::PI * 0.3 * (i + 1) as f64;
            *a = (800.0 * (w * t_s).sin() + 20.0 * self.noise.normal()) as i16;
        }
        Inputs {
            encoder,
            force,
            // The sense line at the sample's own instant, not the loop's.
            led_sense: self.led.is_on(t_s),
            analog,
        }
    }

    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn rec(&self) -> std::sync::MutexGuard<'_, SimRecord> {
        self.record.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn run(&mut self, first: SimPort, stop: &AtomicBool) {
        let mut port = Some(first);
        let mut decoder = FrameDecoder::new();
        let mut out: Vec<u8> = Vec::with_capacity(16 * 1024);
        let mut buf = [0u8; 512];
        let mut cable = Cable::new(
            self.cfg.disconnect_after_s,
            self.cfg.reconnect_after_s,
            self.cfg.link.clone(),
        );
        while !stop.load(Ordering::SeqCst) {
            let now = self.now_s();
            // Link faults.
            if port.is_some() && cable.pull_due(now) {
                port = None;
                out.clear();
                self.core.link_lost();
                self.rec().disconnects.push((now, None));
            }
            if port.is_none() {
                if let Some(p) = cable.replug(now) {
                    port = Some(p);
                    decoder = FrameDecoder::new();
                    if let Some(last) = self.rec().disconnects.last_mut() {
                        last.1 = Some(now);
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            let p = port.as_mut().expect("port checked above");

            // Host commands.
            match p.master.read(&mut buf) {
                Ok(n) if n > 0 => {
                    let mut replies = Vec::new();
                    decoder.push(&buf[..n], |f| replies.push(f));
                    for f in replies {
                        let reply = self.core.on_frame(&f);
                        let mut b = [0u8; MAX_FRAME];
                        let len = reply.to_frame().encode(&mut b);
                        out.extend_from_slice(&b[..len]);
                    }
                }
                _ => {}
            }

            let world = self.world.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let led = self.core.outputs().led_on || world.led_button;
            if led != self.led_state {
                self.led_state = led;
                self.led.set(now, led);
                self.rec().led_edges_s.push((now, led));
            }

            // Samples due up to now, on the device's own clock.
            if self.core.streaming() {
                let now_us = self.device_us_at(now) as u64;
                let period = self.core.period_us() as u64;
                let mut next = self.next_sample_us.unwrap_or(now_us);
                while next <= now_us {
                    let t = self.true_time_of_device_us(next);
                    let inputs = self.inputs_at(t, &world);
                    if let Some(s) = self.core.sample(next as u32, &inputs) {
                        let s = self.lie(s, t);
                        self.emit(s, &mut out);
                    }
                    next += period;
                }
                self.next_sample_us = Some(next);
            } else {
                self.next_sample_us = None;
            }

            let dropped = write_queued(&mut p.master, &mut out, OUT_QUEUE_LIMIT);
            if dropped > 0 {
                self.rec().overflow_bytes += dropped as u64;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// The content faults due at simulator time `t_s`.
    fn lie(
        &mut self,
        mut s: crate::protocol::daq::Sample,
        t_s: f64,
    ) -> crate::protocol::daq::Sample {
        let seq = s.seq;
        let mut lied = false;
        for (f, told) in self.cfg.content_faults.iter().zip(&mut self.lies_told) {
            if t_s >= f.at_s && (f.samples == 0 || *told < f.samples) {
                *told += 1;
                lied |= f.apply(&mut s);
            }
        }
        if lied {
            self.rec().lied.insert(seq);
        }
        s
    }

    fn emit(&mut self, s: crate::protocol::daq::Sample, out: &mut Vec<u8>) {
        let mut b = [0u8; MAX_FRAME];
        let len = s.to_frame().encode(&mut b);
        let mut rec = self.record.lock().unwrap_or_else(|e| e.into_inner());
        rec.frames_generated += 1;
        rec.first_seq.get_or_insert(s.seq);
        rec.last_seq = Some(s.seq);
        if self.faults.chance(self.cfg.drop_frame_rate) {
            rec.dropped.insert(s.seq);
            return;
        }
        if corrupt_bytes(&mut b[..len], self.cfg.corrupt_byte_rate, &mut self.faults) {
            rec.corrupted.insert(s.seq);
        } else {
            rec.frames_sent_clean += 1;
        }
        out.extend_from_slice(&b[..len]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_faults_parse_and_apply() {
        let f = ContentFault::parse("timestamp@3=-0.5x1").unwrap();
        assert_eq!(
            f,
            ContentFault {
                kind: ContentFaultKind::Timestamp,
                at_s: 3.0,
                value: -0.5,
                samples: 1
            }
        );
        let mut s = crate::protocol::daq::Sample {
            seq: 10,
            t_us: 200_000,
            ..Default::default()
        };
        assert!(f.apply(&mut s));
        assert_eq!(
            s.t_us,
            (200_000i64 - 500_000) as u32,
            "wraps like the device counter"
        );
        let f = ContentFault::parse("sequence@0=+2000000000").unwrap();
        assert_eq!(f.samples, 0, "no xN: lasting");
        assert!(f.apply(&mut s));
        assert_eq!(s.seq, 2_000_000_010);
        let f = ContentFault::parse("force@1=2147483647x5").unwrap();
        assert!(f.apply(&mut s));
        assert_eq!(s.force[0], i32::MAX);
        for bad in [
            "time@1=1",
            "force@x=1",
            "force@1",
            "encoder@1=1e20",
            "force@-1=5",
            "force@1=5xq",
        ] {
            let e = ContentFault::parse(bad).unwrap_err();
            assert!(e.contains(bad), "{e}");
        }
    }
}
