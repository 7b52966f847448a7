//! Fuzzing on stable Rust: a mutational, structure-aware harness for every
//! decoder and reader that takes bytes from outside the program (the DAQ
//! and Shimmer wire decoders, the CSV and JSON readers, the AVI reader).
//!
//! No coverage feedback and no extra crates: each input is a mutation of a
//! seed that the project's own writers and device-side encoders produced
//! (so inputs start deep inside the formats), the choices come from a
//! splitmix64 generator seeded by `--seed`, and a run is repeatable.
//! Readers that take a `&Path` are called on a real file (on `/dev/shm`
//! when there is one), which is the path a user's file takes.
//!
//! Each input runs under `catch_unwind`; a panic is counted and its input
//! saved for replay ([`replay`]). The slowest input is timed, run again,
//! and saved when it is still slower than [`SLOW_INPUT_S`]; a watchdog
//! saves an input that runs past [`HANG_S`]. With [`TrackingAlloc`] as the global allocator (the
//! binary and `tests/fuzz.rs` install it) the largest single allocation of
//! each input is measured and an input asking for more than
//! [`ALLOC_LIMIT_BYTES`] is a finding too: a header that claims gigabytes
//! must not get them.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod corpus;
mod mutate;
mod targets;

use corpus::*;
pub use mutate::*;
pub use targets::*;

/// An input slower than this is saved (it is reported in any case).
pub const SLOW_INPUT_S: f64 = 1.0;
/// The watchdog saves and reports an input still running after this.
pub const HANG_S: f64 = 10.0;
/// No input of at most a few hundred KiB needs a single allocation this big.
pub const ALLOC_LIMIT_BYTES: usize = 64 << 20;
/// Inputs never grow past this (mutations that insert are capped).
pub const MAX_INPUT_BYTES: usize = 1 << 20;
/// At most this many panicking inputs are written per target.
const MAX_SAVED: usize = 8;

// ---------------------------------------------------------------------------
// Randomness
// ---------------------------------------------------------------------------

/// splitmix64 (Steele, Lea, Flood 2014): fast, any seed is good.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    pub fn one_in(&mut self, n: usize) -> bool {
        self.below(n) == 0
    }

    pub fn byte(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }

    /// Mostly small, sometimes up to `max`: lengths of chunks and runs.
    pub fn size(&mut self, max: usize) -> usize {
        let cap = match self.below(8) {
            0..=4 => 16,
            5 | 6 => 256,
            _ => max,
        };
        1 + self.below(cap.min(max).max(1))
    }
}

/// FNV-1a of the input: per-input choices (chunk sizes, reader flags) come
/// from the input itself, so a saved input replays exactly.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Feeds `data` in chunks of random sizes (1 byte to all of it, seeded by
/// the input), as a serial port delivers a stream.
pub fn chunked(data: &[u8], mut each: impl FnMut(&[u8])) {
    let mut rng = SplitMix64::new(fnv1a(data));
    let mut rest = data;
    while !rest.is_empty() {
        let n = match rng.below(4) {
            0 => 1,
            1 => 1 + rng.below(8),
            2 => 1 + rng.below(200),
            _ => rest.len(),
        }
        .min(rest.len());
        let (a, b) = rest.split_at(n);
        each(a);
        rest = b;
    }
}

// ---------------------------------------------------------------------------
// Allocation tracking
// ---------------------------------------------------------------------------

static LARGEST_ALLOC: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, noting the largest single request. A load and a
/// compare per allocation; the atomic is written only on a new maximum.
pub struct TrackingAlloc;

#[inline]
fn note_alloc(size: usize) {
    if size > LARGEST_ALLOC.load(Ordering::Relaxed) {
        LARGEST_ALLOC.fetch_max(size, Ordering::Relaxed);
    }
}

// SAFETY: every call is passed to `System` unchanged.
unsafe impl GlobalAlloc for TrackingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_alloc(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Whether [`TrackingAlloc`] is the global allocator of this process.
pub fn allocation_tracked() -> bool {
    LARGEST_ALLOC.store(0, Ordering::Relaxed);
    let probe: Vec<u8> = Vec::with_capacity(black_box(123_457));
    black_box(&probe);
    LARGEST_ALLOC.load(Ordering::Relaxed) >= 123_457
}

// ---------------------------------------------------------------------------
// The engine
// ---------------------------------------------------------------------------

/// What a target made of one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Decoded or read something.
    Accepted,
    /// Refused with an error (the right answer to most mutations).
    Rejected,
}

/// One fuzzing campaign's input.
pub struct Campaign<'a> {
    pub name: &'a str,
    pub corpus: Vec<Vec<u8>>,
    pub kind: InputKind,
    pub structure: Option<StructureOp>,
    pub post: Option<StructureOp>,
    pub inputs: u64,
    pub seed: u64,
    /// Where findings (panicking, slow, hanging, over-allocating inputs) go;
    /// created only when there is one.
    pub save_dir: PathBuf,
}

#[derive(Debug, Clone, Default)]
pub struct FuzzReport {
    pub target: String,
    pub corpus: usize,
    pub inputs: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub elapsed_s: f64,
    pub panics: u64,
    /// The first panic's message and location.
    pub first_panic: Option<String>,
    /// Saved panicking inputs (the first few).
    pub saved: Vec<PathBuf>,
    pub slowest_s: f64,
    /// The slowest input run again (best of three): a stall of the
    /// machine shows as a large `slowest_s` and a small figure here.
    pub slowest_again_s: f64,
    /// Saved when slower than [`SLOW_INPUT_S`].
    pub slowest_saved: Option<PathBuf>,
    /// Inputs the watchdog found running past [`HANG_S`].
    pub hangs: u64,
    /// Largest single allocation of any input (None: not tracked).
    pub largest_alloc_bytes: Option<usize>,
    /// Inputs with an allocation above [`ALLOC_LIMIT_BYTES`] (saved).
    pub big_allocs: u64,
    pub big_alloc_saved: Vec<PathBuf>,
    pub errors: Vec<String>,
}

impl FuzzReport {
    pub fn inputs_per_s(&self) -> f64 {
        self.inputs as f64 / self.elapsed_s.max(1e-9)
    }

    /// No panic, hang or oversized allocation.
    pub fn clean(&self) -> bool {
        self.panics == 0 && self.hangs == 0 && self.big_allocs == 0 && self.errors.is_empty()
    }

    pub fn line(&self) -> String {
        let alloc = self
            .largest_alloc_bytes
            .map_or("not tracked".to_string(), |b| {
                format!("{:.1} KiB", b as f64 / 1024.0)
            });
        format!(
            "{:<20} {:>10} inputs in {:>7.1} s = {:>8.0}/s  ({} accepted, {} rejected)  panics {}  hangs {}  slowest {:.3} ms ({:.3} ms run again)  largest allocation {} ({} over {} MiB)",
            self.target,
            self.inputs,
            self.elapsed_s,
            self.inputs_per_s(),
            self.accepted,
            self.rejected,
            self.panics,
            self.hangs,
            self.slowest_s * 1e3,
            self.slowest_again_s * 1e3,
            alloc,
            self.big_allocs,
            ALLOC_LIMIT_BYTES >> 20
        )
    }
}

thread_local! {
    static FUZZING: Cell<bool> = const { Cell::new(false) };
}
static LAST_PANIC: Mutex<Option<String>> = Mutex::new(None);
/// Set by the hook; a panic the target caught itself is forgotten.
static PANIC_NOTED: AtomicBool = AtomicBool::new(false);
/// One campaign at a time per process: each replaces the panic hook.
static CAMPAIGN: Mutex<()> = Mutex::new(());

type Hook = Box<dyn Fn(&panic::PanicHookInfo<'_>) + Sync + Send + 'static>;

/// Panics on the fuzzing thread are recorded, not printed; any other
/// thread's go to the hook that was there before. Restored on drop.
struct QuietHook {
    previous: Option<Arc<Hook>>,
}

impl QuietHook {
    fn install() -> Self {
        let previous: Arc<Hook> = Arc::new(panic::take_hook());
        let prev = previous.clone();
        panic::set_hook(Box::new(move |info| {
            if FUZZING.with(Cell::get) {
                let msg = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(non-text panic payload)".into());
                let at = info
                    .location()
                    .map_or(String::new(), |l| format!(" at {}:{}", l.file(), l.line()));
                // Bounded and escaped: the message may quote the input.
                let mut msg: String = msg.escape_debug().take(400).collect();
                if msg.len() >= 400 {
                    msg.push('…');
                }
                *LAST_PANIC.lock().unwrap_or_else(|e| e.into_inner()) = Some(format!("{msg}{at}"));
                PANIC_NOTED.store(true, Ordering::Relaxed);
            } else {
                prev(info);
            }
        }));
        FUZZING.with(|f| f.set(true));
        Self {
            previous: Some(previous),
        }
    }
}

impl Drop for QuietHook {
    fn drop(&mut self) {
        FUZZING.with(|f| f.set(false));
        // Our hook holds the other reference; drop it first.
        drop(panic::take_hook());
        if let Some(prev) = self.previous.take() {
            match Arc::try_unwrap(prev) {
                Ok(h) => panic::set_hook(h),
                Err(shared) => panic::set_hook(Box::new(move |i| shared(i))),
            }
        }
    }
}

fn save(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let p = dir.join(name);
    std::fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(p)
}

/// Shared with the watchdog: the running input and since when.
struct Current {
    started_ns: AtomicU64,
    index: AtomicU64,
    bytes: Mutex<Vec<u8>>,
    done: AtomicBool,
    hangs: AtomicU64,
    hang_saved: Mutex<Vec<PathBuf>>,
}

const IDLE: u64 = u64::MAX;

fn watchdog(cur: Arc<Current>, origin: Instant, name: String, dir: PathBuf) {
    let mut reported = IDLE;
    while !cur.done.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(200));
        let s = cur.started_ns.load(Ordering::Relaxed);
        let idx = cur.index.load(Ordering::Relaxed);
        if s == IDLE || idx == reported {
            continue;
        }
        let running_s = (origin.elapsed().as_nanos() as u64).saturating_sub(s) as f64 * 1e-9;
        if running_s > HANG_S {
            reported = idx;
            cur.hangs.fetch_add(1, Ordering::Relaxed);
            let bytes = cur.bytes.lock().unwrap_or_else(|e| e.into_inner()).clone();
            if let Ok(p) = save(&dir, &format!("hang-{name}-{idx}.bin"), &bytes) {
                cur.hang_saved
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(p);
            }
        }
    }
}

/// Runs `target` on `c.inputs` mutated inputs and reports what happened.
pub fn fuzz(c: Campaign<'_>, mut target: impl FnMut(&[u8]) -> Outcome) -> FuzzReport {
    let _one = CAMPAIGN.lock().unwrap_or_else(|e| e.into_inner());
    let tracked = allocation_tracked();
    let mut rep = FuzzReport {
        target: c.name.to_string(),
        corpus: c.corpus.len(),
        largest_alloc_bytes: tracked.then_some(0),
        ..Default::default()
    };
    let mut rng = SplitMix64::new(c.seed ^ fnv1a(c.name.as_bytes()));
    let origin = Instant::now();
    let cur = Arc::new(Current {
        started_ns: AtomicU64::new(IDLE),
        index: AtomicU64::new(0),
        bytes: Mutex::new(Vec::new()),
        done: AtomicBool::new(false),
        hangs: AtomicU64::new(0),
        hang_saved: Mutex::new(Vec::new()),
    });
    let dog = {
        let (cur, name, dir) = (cur.clone(), c.name.to_string(), c.save_dir.clone());
        std::thread::spawn(move || watchdog(cur, origin, name, dir))
    };
    let mut input = Vec::new();
    let mut slowest = Vec::new();
    let hook = QuietHook::install();
    for i in 0..c.inputs {
        mutate(&c.corpus, c.kind, c.structure, c.post, &mut rng, &mut input);
        {
            let mut b = cur.bytes.lock().unwrap_or_else(|e| e.into_inner());
            b.clear();
            b.extend_from_slice(&input);
        }
        cur.index.store(i, Ordering::Relaxed);
        if tracked {
            LARGEST_ALLOC.store(0, Ordering::Relaxed);
        }
        let t0 = Instant::now();
        cur.started_ns.store(
            t0.duration_since(origin).as_nanos() as u64,
            Ordering::Relaxed,
        );
        let r = panic::catch_unwind(AssertUnwindSafe(|| target(&input)));
        let dt = t0.elapsed().as_secs_f64();
        cur.started_ns.store(IDLE, Ordering::Relaxed);
        let largest = LARGEST_ALLOC.load(Ordering::Relaxed);
        if r.is_ok() && PANIC_NOTED.swap(false, Ordering::Relaxed) {
            LAST_PANIC.lock().unwrap_or_else(|e| e.into_inner()).take();
        }
        match r {
            Ok(Outcome::Accepted) => rep.accepted += 1,
            Ok(Outcome::Rejected) => rep.rejected += 1,
            Err(_) => {
                rep.panics += 1;
                PANIC_NOTED.store(false, Ordering::Relaxed);
                if rep.first_panic.is_none() {
                    rep.first_panic = LAST_PANIC
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .take()
                        .or(Some("(no message)".into()));
                }
                if rep.saved.len() < MAX_SAVED {
                    match save(&c.save_dir, &format!("panic-{}-{i}.bin", c.name), &input) {
                        Ok(p) => rep.saved.push(p),
                        Err(e) => rep.errors.push(e),
                    }
                }
            }
        }
        if dt > rep.slowest_s {
            rep.slowest_s = dt;
            slowest.clone_from(&input);
        }
        if tracked {
            let big = largest > ALLOC_LIMIT_BYTES;
            if let Some(m) = rep.largest_alloc_bytes.as_mut() {
                *m = (*m).max(largest);
            }
            if big {
                rep.big_allocs += 1;
                if rep.big_alloc_saved.len() < MAX_SAVED {
                    match save(&c.save_dir, &format!("alloc-{}-{i}.bin", c.name), &input) {
                        Ok(p) => rep.big_alloc_saved.push(p),
                        Err(e) => rep.errors.push(e),
                    }
                }
            }
        }
        rep.inputs += 1;
    }
    // A busy machine stalls any input now and then: the slowest is run
    // again, and only an input that is slow again is a finding.
    if rep.inputs > 0 {
        rep.slowest_again_s = (0..3)
            .map(|_| {
                let t0 = Instant::now();
                let _ = panic::catch_unwind(AssertUnwindSafe(|| target(&slowest)));
                t0.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
    }
    drop(hook);
    rep.elapsed_s = origin.elapsed().as_secs_f64();
    cur.done.store(true, Ordering::Relaxed);
    let _ = dog.join();
    rep.hangs = cur.hangs.load(Ordering::Relaxed);
    if rep.slowest_again_s > SLOW_INPUT_S {
        match save(&c.save_dir, &format!("slow-{}.bin", c.name), &slowest) {
            Ok(p) => rep.slowest_saved = Some(p),
            Err(e) => rep.errors.push(e),
        }
    }
    let hang_saved = std::mem::take(&mut *cur.hang_saved.lock().unwrap_or_else(|e| e.into_inner()));
    rep.saved.extend(hang_saved);
    rep
}
