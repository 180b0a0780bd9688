//! The corrupt dataset file the fuzz job found (issue 16, item 10), kept as a regression case:
//! the mcap crate panics on it ("range start index 9 out of range for slice of length 8"), and
//! the broker's reader keeps the records before it, as before a tear, instead of stopping the
//! process (`common::panic_guard`). Made with `cargo bench -p fuzz --bench fuzz -- --only "broker dataset
//! MCAP" --save-panics DIR` against a reader without the guard.

use std::path::Path;

fn corrupt() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/corrupt-dataset.mcap")
}

#[test]
fn the_mcap_crate_still_panics_on_the_file() {
    // If this starts to fail, the mcap crate no longer panics here: the guard may be kept, but
    // this file no longer tests it.
    let bytes = std::fs::read(corrupt()).unwrap();
    let r = std::panic::catch_unwind(|| {
        if let Ok(stream) = mcap::MessageStream::new(&bytes) {
            for m in stream {
                let _ = m;
            }
        }
    });
    assert!(
        r.is_err(),
        "the mcap crate read the corrupt file without panicking"
    );
}

#[test]
fn the_broker_keeps_the_records_before_the_tear_without_panicking() {
    let (learner, _, _, records) = broker::store::read_dataset(&corrupt()).unwrap();
    assert_eq!(learner, "right");
    let seqs: Vec<u64> = records.iter().map(|r| r.seq).collect();
    assert_eq!(seqs, [0, 1, 2], "the 3 records before the corrupt chunk");
}
