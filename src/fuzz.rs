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
// Mutation
// ---------------------------------------------------------------------------

/// How an input is mutated: as bytes, or as text (lines and fields).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    Binary,
    Text,
}

/// A mutation that knows the format (fields at their offsets, checksums).
pub type StructureOp = fn(&mut Vec<u8>, &mut SplitMix64);

const BOUNDARY_BYTES: [u8; 6] = [0x00, 0xFF, 0x7F, 0x80, 0x01, 0xFE];

/// Integers at the edges of the widths the formats use (u8 to u64, the
/// 24-bit ADC and Shimmer timestamps, AVI's 1 GiB bound).
const BOUNDARY_INTS: [u64; 20] = [
    0,
    1,
    2,
    0x7F,
    0x80,
    0xFF,
    0x7FFF,
    0x8000,
    0xFFFF,
    0x7F_FFFF,
    0x80_0000,
    0xFF_FFFF,
    0x100_0000,
    0x3FFF_FFFF,
    0x4000_0000,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFE,
    0xFFFF_FFFF,
    u64::MAX,
];

/// What a hostile or damaged file puts where a number belongs.
const HOSTILE_TOKENS: [&str; 36] = [
    "NaN",
    "nan",
    "inf",
    "-inf",
    "Infinity",
    "-Infinity",
    "1e308",
    "-1e308",
    "1e309",
    "-1e309",
    "1e-400",
    "-0",
    "4294967295",
    "4294967296",
    "2147483648",
    "-2147483649",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "340282366920938463463374607431768211456",
    "0x1F",
    "1_000",
    "+1",
    "1e",
    ".",
    "-",
    "",
    " ",
    "null",
    "true",
    "\"\"",
    "[]",
    "{}",
    "\u{663}",
    "\u{202e}",
    "\u{1d7d9}",
];

const CONTROL: [&[u8]; 12] = [
    b"\0",
    b"\x01",
    b"\x1b[2J",
    b"\r",
    b"\r\n",
    b"\n",
    b"\t",
    b"\x7f",
    b"\xff",
    b"\xc3",
    b"\xe2\x82",
    b"\xef\xbb\xbf",
];

fn clamp_len(v: &mut Vec<u8>) {
    v.truncate(MAX_INPUT_BYTES);
}

fn write_le(v: &mut [u8], at: usize, value: u64, width: usize) {
    for (k, b) in value.to_le_bytes().iter().take(width).enumerate() {
        if let Some(x) = v.get_mut(at + k) {
            *x = *b;
        }
    }
}

/// A boundary integer, its negation or a neighbour.
fn boundary_int(rng: &mut SplitMix64) -> u64 {
    let v = BOUNDARY_INTS[rng.below(BOUNDARY_INTS.len())];
    match rng.below(4) {
        0 => v.wrapping_neg(),
        1 => v.wrapping_add(1),
        2 => v.wrapping_sub(1),
        _ => v,
    }
}

/// Writes a boundary integer little-endian over a field (at an offset
/// aligned to its width half the time, as fields are laid out).
pub fn overwrite_int(v: &mut [u8], rng: &mut SplitMix64) {
    if v.is_empty() {
        return;
    }
    let width = [1, 2, 3, 4, 8][rng.below(5)];
    let mut at = rng.below(v.len());
    if rng.one_in(2) {
        at -= at % width;
    }
    write_le(v, at, boundary_int(rng), width);
}

fn pick_range(len: usize, rng: &mut SplitMix64) -> (usize, usize) {
    let a = rng.below(len + 1);
    let n = rng.size(len - a + 1).min(len - a);
    (a, a + n)
}

fn mutate_bytes(v: &mut Vec<u8>, others: &[Vec<u8>], rng: &mut SplitMix64) {
    let len = v.len();
    match rng.below(12) {
        0 if len > 0 => {
            let i = rng.below(len);
            v[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            v[i] = BOUNDARY_BYTES[rng.below(BOUNDARY_BYTES.len())];
        }
        2 => overwrite_int(v, rng),
        3 if len > 0 => {
            let i = rng.below(len);
            v[i] = rng.byte();
        }
        4 => {
            // Insert random bytes.
            let at = rng.below(len + 1);
            let n = rng.size(64);
            let ins: Vec<u8> = (0..n).map(|_| rng.byte()).collect();
            v.splice(at..at, ins);
        }
        5 => {
            let (a, b) = pick_range(len, rng);
            v.drain(a..b);
        }
        6 => {
            // Duplicate a chunk, sometimes many times.
            let (a, b) = pick_range(len, rng);
            let piece = v[a..b].to_vec();
            let times = if rng.one_in(8) { rng.size(64) } else { 1 };
            let at = rng.below(v.len() + 1);
            for _ in 0..times {
                v.splice(at..at, piece.iter().copied());
                if v.len() > MAX_INPUT_BYTES {
                    break;
                }
            }
        }
        7 if !others.is_empty() => {
            // Splice: our head, another seed's tail.
            let o = &others[rng.below(others.len())];
            let cut = rng.below(len + 1);
            let from = rng.below(o.len() + 1);
            v.truncate(cut);
            v.extend_from_slice(&o[from..]);
        }
        8 => v.truncate(rng.below(len + 1)),
        9 => {
            let at = rng.below(len + 1);
            let n = if rng.one_in(4) { 4096 } else { rng.size(512) };
            v.splice(at..at, std::iter::repeat_n(0u8, n));
        }
        10 if len > 0 => {
            let i = rng.below(len);
            v[i] = v[i].wrapping_add((rng.below(33) as u8).wrapping_sub(16));
        }
        _ if len > 1 => {
            // Swap two bytes (field order).
            let (i, j) = (rng.below(len), rng.below(len));
            v.swap(i, j);
        }
        _ => v.push(rng.byte()),
    }
    clamp_len(v);
}

fn line_spans(v: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut a = 0;
    for (i, &b) in v.iter().enumerate() {
        if b == b'\n' {
            out.push((a, i + 1));
            a = i + 1;
        }
    }
    if a < v.len() {
        out.push((a, v.len()));
    }
    out
}

/// The token (number, word) around a random position.
fn token_at(v: &[u8], rng: &mut SplitMix64) -> Option<(usize, usize)> {
    if v.is_empty() {
        return None;
    }
    let is_tok = |b: u8| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'-' | b'+' | b'_');
    let mut i = rng.below(v.len());
    // Move to the next token start.
    while i < v.len() && !is_tok(v[i]) {
        i += 1;
    }
    if i == v.len() {
        return None;
    }
    let mut a = i;
    while a > 0 && is_tok(v[a - 1]) {
        a -= 1;
    }
    let mut b = i;
    while b < v.len() && is_tok(v[b]) {
        b += 1;
    }
    Some((a, b))
}

fn mutate_text(v: &mut Vec<u8>, others: &[Vec<u8>], rng: &mut SplitMix64) {
    match rng.below(10) {
        0..=2 => {
            // A field's value becomes a hostile number or word.
            if let Some((a, b)) = token_at(v, rng) {
                let t = HOSTILE_TOKENS[rng.below(HOSTILE_TOKENS.len())];
                v.splice(a..b, t.bytes());
            }
        }
        3 => {
            let at = rng.below(v.len() + 1);
            let c = CONTROL[rng.below(CONTROL.len())];
            v.splice(at..at, c.iter().copied());
        }
        4 => {
            // Delete, duplicate or swap whole lines.
            let lines = line_spans(v);
            if !lines.is_empty() {
                let (a, b) = lines[rng.below(lines.len())];
                match rng.below(3) {
                    0 => {
                        v.drain(a..b);
                    }
                    1 => {
                        let l = v[a..b].to_vec();
                        let times = if rng.one_in(8) { rng.size(1000) } else { 1 };
                        for _ in 0..times {
                            v.splice(b..b, l.iter().copied());
                            if v.len() > MAX_INPUT_BYTES {
                                break;
                            }
                        }
                    }
                    _ => {
                        let (c, d) = lines[rng.below(lines.len())];
                        if d <= a {
                            let second = v[a..b].to_vec();
                            let first = v[c..d].to_vec();
                            v.splice(a..b, first);
                            v.splice(c..d, second);
                        }
                    }
                }
            }
        }
        5 => {
            let at = rng.below(v.len() + 1);
            let sep = b",\n\":{}[] ;="[rng.below(11)];
            let n = if rng.one_in(8) { rng.size(300) } else { 1 };
            v.splice(at..at, std::iter::repeat_n(sep, n));
        }
        6 => {
            // A huge token: digits, letters or one very long line.
            let at = rng.below(v.len() + 1);
            let c = b"9x0."[rng.below(4)];
            let n = if rng.one_in(16) {
                1 << 16
            } else {
                rng.size(4096)
            };
            v.splice(at..at, std::iter::repeat_n(c, n));
        }
        _ => mutate_bytes(v, others, rng),
    }
    clamp_len(v);
}

/// One input: a seed, one to eight mutations, then the target's fix-up.
pub fn mutate(
    corpus: &[Vec<u8>],
    kind: InputKind,
    structure: Option<StructureOp>,
    post: Option<StructureOp>,
    rng: &mut SplitMix64,
    out: &mut Vec<u8>,
) {
    out.clear();
    if corpus.is_empty() || rng.one_in(64) {
        let n = rng.size(512);
        out.extend((0..n).map(|_| rng.byte()));
        return;
    }
    out.extend_from_slice(&corpus[rng.below(corpus.len())]);
    let n = 1 << rng.below(4);
    for _ in 0..n {
        match (structure, rng.below(4)) {
            (Some(op), 0) => op(out, rng),
            _ => match kind {
                InputKind::Binary => mutate_bytes(out, corpus, rng),
                InputKind::Text => mutate_text(out, corpus, rng),
            },
        }
    }
    if let Some(op) = post {
        op(out, rng);
    }
    clamp_len(out);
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

fn accepted(ok: bool) -> Outcome {
    if ok {
        Outcome::Accepted
    } else {
        Outcome::Rejected
    }
}

/// Writes the input as `name` in `dir` (replacing the last one).
fn as_file(dir: &Path, name: &str, input: &[u8]) -> PathBuf {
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
// Structure-aware mutations
// ---------------------------------------------------------------------------

/// Positions just after each DAQ sync pair (the frame header).
fn daq_frames(v: &[u8]) -> Vec<usize> {
    use crate::protocol::daq::SYNC;
    v.windows(2)
        .enumerate()
        .filter(|(_, w)| *w == SYNC)
        .map(|(i, _)| i)
        .collect()
}

/// A boundary value into a field of one DAQ frame: kind, length, or a
/// payload word (counts, timestamp, sequence).
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
fn daq_field(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    let frames = daq_frames(v);
    if frames.is_empty() {
        return overwrite_int(v, rng);
    }
    let at = frames[rng.below(frames.len())];
    match rng.below(4) {
        0 => write_le(v, at + 2, boundary_int(rng), 1),
        1 => write_le(v, at + 3, rng.below(70) as u64, 1),
        _ => {
            let off = at + 4 + 4 * rng.below(12);
            write_le(v, off, boundary_int(rng), 4);
        }
    }
}

/// Recomputes the CRC of every whole frame most of the time, so mutated
/// contents pass the checksum and reach the message parsers (a device
/// that lies with valid checksums).
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
fn daq_fix_crcs(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    use crate::protocol::daq::{CRC_LEN, HEADER_LEN, MAX_PAYLOAD, SYNC, crc16};
    if rng.one_in(4) {
        return;
    }
    let mut i = 0;
    while i + HEADER_LEN <= v.len() {
        if v[i..i + 2] != SYNC {
            i += 1;
            continue;
        }
        let n = v[i + 3] as usize;
        let end = i + HEADER_LEN + n;
        if n > MAX_PAYLOAD || end + CRC_LEN > v.len() {
            i += 1;
            continue;
        }
        let crc = crc16(&v[i + 2..end]).to_le_bytes();
        v[end..end + CRC_LEN].copy_from_slice(&crc);
        i = end + CRC_LEN;
    }
}

/// A boundary value into an AVI field: a chunk size, the header's frame
/// size, the stream's rate and scale, an index entry's offset or length.
// A `StructureOp`, whose inputs may grow; this one only overwrites.
#[allow(clippy::ptr_arg)]
fn avi_field(v: &mut Vec<u8>, rng: &mut SplitMix64) {
    const IDS: [&[u8; 4]; 8] = [
        b"RIFF", b"LIST", b"avih", b"strh", b"strf", b"movi", b"idx1", b"00dc",
    ];
    let id = IDS[rng.below(IDS.len())];
    let hits: Vec<usize> = v
        .windows(4)
        .enumerate()
        .filter(|(_, w)| w == id)
        .map(|(i, _)| i)
        .collect();
    if hits.is_empty() {
        return overwrite_int(v, rng);
    }
    let at = hits[rng.below(hits.len())];
    let field = match (id, rng.below(3)) {
        // avih: width and height at +8+32, +8+36.
        (b"avih", 0) => at + 40,
        (b"avih", 1) => at + 44,
        // strh: scale and rate at +8+20, +8+24.
        (b"strh", 0) => at + 28,
        (b"strh", 1) => at + 32,
        // idx1: an entry's offset or length.
        (b"idx1", 0 | 1) => {
            let entries = (v.len().saturating_sub(at + 8)) / 16;
            at + 8 + 16 * rng.below(entries.max(1)) + 8 + 4 * rng.below(2)
        }
        _ => at + 4,
    };
    write_le(v, field, boundary_int(rng), 4);
}

// ---------------------------------------------------------------------------
// Target bodies
// ---------------------------------------------------------------------------

mod run {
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
        use crate::run::store::{DAQ_FILE, DaqTable};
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
        use crate::run::store::{SIGNALS_FILE, Signals};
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
        let p = as_file(dir, crate::recorder::VIDEO_FRAMES_FILE, input);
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
        use crate::run::store::{RUN_FILE, RunMeta};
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
        use crate::run::calibration::ForceCalibration;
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
        use crate::model::results::{RESULTS_FILE, Results};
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
        let p = as_file(dir, crate::recorder::VIDEO_FILE, input);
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

// ---------------------------------------------------------------------------
// Seed corpora: what the project itself writes
// ---------------------------------------------------------------------------

mod seeds {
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
        use crate::protocol::shimmer::DeviceConfig;
        use crate::sim::shimmer::{ImuSegment, ShimmerSimConfig, simulate_offline};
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
        use crate::run::store::{DAQ_HEADER, StreamWriter, daq_row};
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
        use crate::recorder::VIDEO_FRAMES_HEADER;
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
        use crate::analysis::imu_angles::ImuAngles;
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
        use crate::acquisition::shimmer::{ImuOutage, ImuReaderStats};
        use crate::clock::ClockFit;
        use crate::run::imu::{
            IMU_SCHEMA, IMU_VERSION, ImuAnglesInfo, ImuSensorSummary, ImuSummary,
        };
        use crate::sim::shimmer::ImuSegment;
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
            disconnects: vec![ImuOutage {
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
        crate::run::files::write_json_atomic(&p, &s).map_err(err)?;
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
        let full = read(&dir.join(crate::run::store::RUN_FILE))?;
        RunMeta::default().save(dir).map_err(err)?;
        let empty = read(&dir.join(crate::run::store::RUN_FILE))?;
        Ok(vec![full, empty])
    }

    pub fn calibration_json(dir: &Path) -> Corpus {
        use crate::run::calibration::{ForceCalibration, Verification};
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
        use crate::model::results::{Check, KickRow, Quality, Results, SegmentRow, Verdict};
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
        let p = dir.join(crate::model::results::RESULTS_FILE);
        crate::run::files::write_atomic(&p, r.to_json_pretty().as_bytes()).map_err(err)?;
        Ok(vec![read(&p)?])
    }

    /// Three 16×16 frames from the AVI writer, finished (with its index)
    /// and cut short (no index, as a crash leaves it).
    pub fn avi(dir: &Path) -> Corpus {
        use crate::video::avi::AviWriter;
        use crate::video::image::RgbImage;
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
