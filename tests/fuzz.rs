//! The short fuzz pass CI runs (`poolside bench fuzz` runs the long one):
//! every target takes 20 000 mutated inputs with no panic, hang or huge
//! allocation, and the engine is shown to catch each of those.

use poolside::fuzz::{
    ALLOC_LIMIT_BYTES, Campaign, InputKind, Outcome, TARGETS, TrackingAlloc, fuzz,
    largest_allocation_during, run_target, seed_outcomes,
};
use std::path::PathBuf;

// Measures the largest allocation of each input (see `poolside::fuzz`).
#[global_allocator]
static ALLOC: TrackingAlloc = TrackingAlloc;

const INPUTS: u64 = 20_000;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("poolside-fuzz-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn every_target_survives_a_short_pass() {
    let save = scratch("findings");
    let mut bad = Vec::new();
    for t in TARGETS {
        let r = run_target(t, INPUTS, 13, &save);
        println!("{}", r.line());
        assert_eq!(r.inputs, INPUTS, "{}: not every input ran", t.name);
        assert_eq!(r.accepted + r.rejected + r.panics, INPUTS, "{}", t.name);
        // Mutations that keep a file readable and ones that break it: the
        // inputs reach the reader's insides and its error paths.
        assert!(r.accepted > 0, "{}: no input was accepted", t.name);
        assert!(r.rejected > 0, "{}: no input was rejected", t.name);
        assert!(r.largest_alloc_bytes.is_some(), "allocations not tracked");
        if !r.clean() {
            bad.push(format!(
                "{}: first panic {:?}, saved {:?} {:?}, errors {:?}",
                r.line(),
                r.first_panic,
                r.saved,
                r.big_alloc_saved,
                r.errors
            ));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
    assert!(!save.exists(), "nothing to save, nothing saved");
}

#[test]
fn every_seed_corpus_is_read_as_written() {
    for t in TARGETS {
        let o = seed_outcomes(t).unwrap_or_else(|e| panic!("{}: {e}", t.name));
        assert!(!o.is_empty(), "{}: empty corpus", t.name);
        assert_eq!(
            o[0],
            Outcome::Accepted,
            "{}: its own file is refused",
            t.name
        );
    }
}

/// 5000 inputs to a target that panics on any 0xFF byte.
fn run_deliberate(save: &std::path::Path) -> poolside::fuzz::FuzzReport {
    fuzz(
        Campaign {
            name: "deliberate",
            corpus: vec![b"abcdefgh".to_vec()],
            kind: InputKind::Binary,
            structure: None,
            post: None,
            inputs: 5000,
            seed: 1,
            save_dir: save.to_path_buf(),
        },
        |input| {
            if input.contains(&0xFF) {
                panic!("found 0xFF");
            }
            Outcome::Accepted
        },
    )
}

#[test]
fn the_engine_counts_a_panic_and_saves_its_input() {
    let save = scratch("deliberate");
    let r = run_deliberate(&save);
    assert_eq!(r.inputs, 5000);
    assert!(r.panics > 0 && r.panics < 5000, "{}", r.line());
    assert_eq!(r.accepted + r.panics, 5000);
    assert!(!r.clean());
    let m = r.first_panic.clone().unwrap();
    assert!(
        m.contains("found 0xFF") && m.contains("tests/fuzz.rs"),
        "{m}"
    );
    assert!(!r.saved.is_empty());
    for p in &r.saved {
        let bytes = std::fs::read(p).unwrap();
        assert!(
            bytes.contains(&0xFF),
            "{} is not the panicking input",
            p.display()
        );
    }
    // Same seed, same inputs, same findings.
    let again = run_deliberate(&save);
    assert_eq!(again.panics, r.panics);
    assert_eq!(again.saved, r.saved);
    // The panic hook is ours again: a panic caught here still unwinds.
    assert!(std::panic::catch_unwind(|| panic!("after")).is_err());
    std::fs::remove_dir_all(&save).unwrap();
}

#[test]
fn the_engine_times_slow_inputs_and_flags_huge_allocations() {
    let save = scratch("alloc");
    let r = fuzz(
        Campaign {
            name: "greedy",
            corpus: vec![vec![1u8; 64]],
            kind: InputKind::Binary,
            structure: None,
            post: None,
            inputs: 3000,
            seed: 2,
            save_dir: save.clone(),
        },
        |input| {
            if input.first() == Some(&0) {
                std::thread::sleep(std::time::Duration::from_millis(3));
            }
            if input.len() > 100 {
                let v: Vec<u8> = Vec::with_capacity(ALLOC_LIMIT_BYTES + 1);
                std::hint::black_box(&v);
            }
            Outcome::Rejected
        },
    );
    assert_eq!(r.panics, 0);
    assert!(r.slowest_s >= 0.003, "{}", r.line());
    assert!(r.slowest_again_s >= 0.003, "{}", r.line());
    assert!(r.big_allocs > 0, "{}", r.line());
    assert!(r.largest_alloc_bytes.unwrap() > ALLOC_LIMIT_BYTES);
    assert!(!r.clean());
    for p in &r.big_alloc_saved {
        assert!(std::fs::read(p).unwrap().len() > 100);
    }
    std::fs::remove_dir_all(&save).unwrap();
}

/// The fuzzer's first finding: an AVI index claiming 4 GiB was allocated.
#[test]
fn an_avi_claiming_gigabytes_does_not_get_them() {
    use poolside::video::avi::{AviReader, AviWriter};
    let dir = scratch("avi");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("v.avi");
    let jpeg = poolside::protocol::image::RgbImage::new(16, 16)
        .encode_jpeg(60)
        .unwrap();
    let mut w = AviWriter::create(&p, 16, 16, 25, 1).unwrap();
    for _ in 0..3 {
        w.push(&jpeg).unwrap();
    }
    w.finish().unwrap();
    let good = std::fs::read(&p).unwrap();
    let idx1 = good.windows(4).rposition(|w| w == b"idx1").unwrap();
    for field in [idx1 + 4, idx1 + 8 + 12] {
        let mut bad = good.clone();
        bad[field..field + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &bad).unwrap();
        let (_, largest) = largest_allocation_during(|| {
            if let Ok(mut r) = AviReader::open(&p) {
                for k in 0..r.frame_count() {
                    let _ = r.read_jpeg(k);
                }
            }
        });
        let largest = largest.unwrap();
        assert!(
            largest < 1 << 20,
            "field at {field}: {largest} bytes allocated"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
