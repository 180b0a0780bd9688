//! Checkpoints: a run stopped (or checkpointed) half way and resumed ends with the outputs of an
//! uninterrupted run of the same seed, byte for byte; a checkpoint of another run, or a corrupt
//! one, is refused with an error that says why.

use agents::AlgorithmConfig;
use agents::ProcedureRecord;
use common::Setup;
use runner::checkpoint::{self, CheckpointError};
use runner::{outputs, CheckpointConfig, Run, RunContext, RunOutput, RunSpec};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn context() -> &'static RunContext {
    static CTX: OnceLock<RunContext> = OnceLock::new();
    CTX.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/setups/simulation.toml");
        RunContext::of(Setup::load(&path).unwrap()).unwrap()
    })
}

fn spec(algorithm: &str, iterations: usize, seed: u64) -> RunSpec {
    RunSpec {
        algorithm: AlgorithmConfig::shipped(algorithm).unwrap(),
        run: 0,
        iterations,
        seed,
        evaluate_every: 100,
        evaluate_at: Vec::new(),
        execution_sample: 10,
    }
}

/// A scratch folder removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("sgim-ckpt-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn transfer() -> &'static [ProcedureRecord] {
    static T: OnceLock<Vec<ProcedureRecord>> = OnceLock::new();
    T.get_or_init(|| {
        let out = Run::new(context(), &spec("SGIM-PB", 300, 21))
            .execute()
            .unwrap()
            .output;
        assert!(!out.procedures.is_empty());
        out.procedures
    })
}

/// Everything a run writes but its wall time.
fn same(a: &RunOutput, b: &RunOutput, what: &str) {
    assert_eq!(
        outputs::csv_files(std::slice::from_ref(a)),
        outputs::csv_files(std::slice::from_ref(b)),
        "{what}: CSV files"
    );
    assert!(a.procedures == b.procedures, "{what}: procedure records");
    assert_eq!(a.iterations, b.iterations, "{what}");
    assert_eq!(a.teacher_requests, b.teacher_requests, "{what}");
    assert_eq!(a.teacher_failures, b.teacher_failures, "{what}");
    assert_eq!(a.transferred_procedures, b.transferred_procedures, "{what}");
}

fn config(dir: &Path, every: usize) -> CheckpointConfig {
    CheckpointConfig {
        dir: dir.to_path_buf(),
        every,
        share: 0.0,
        args: vec![("note".into(), "kept".into())],
    }
}

/// Stopped by its hook at `stop` (as by SIGTERM), then resumed; and checkpointed every `n / 2`
/// without stopping, then resumed from that checkpoint: both end as the uninterrupted run.
fn resumes_identically(algorithm: &str, n: usize, stop: usize, seed: u64) {
    let ctx = context();
    let s = spec(algorithm, n, seed);
    let tr = if algorithm == "SGIM-TL" {
        Some(transfer())
    } else {
        None
    };
    let whole = Run::new(ctx, &s).transfer(tr).execute().unwrap().output;
    assert_eq!(whole.iterations, n);

    let dir = Scratch::new(&format!("{algorithm}-stop"));
    let (part, stats) = Run::new(ctx, &s)
        .transfer(tr)
        .hook(&mut |_, it| it < stop)
        .checkpoints(Some(&config(&dir.0, 0)))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    assert_eq!(part.iterations, stop);
    assert_eq!(stats.written, 1, "one checkpoint, when stopped");
    let c = checkpoint::read(&checkpoint::path_in(&dir.0)).unwrap();
    assert_eq!(c.done, stop);
    assert_eq!(c.arg("note"), Some("kept"));
    let (resumed, stats) = Run::new(ctx, &s)
        .transfer(tr)
        .resume(Some(c))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    assert_eq!(stats.resumed_from, Some(stop));
    same(&whole, &resumed, &format!("{algorithm} stopped at {stop}"));

    let dir = Scratch::new(&format!("{algorithm}-every"));
    let (checkpointed, stats) = Run::new(ctx, &s)
        .transfer(tr)
        .checkpoints(Some(&config(&dir.0, n / 2)))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    assert_eq!(stats.written, 1, "at n / 2, never after the last iteration");
    same(&whole, &checkpointed, &format!("{algorithm} checkpointed"));
    let c = checkpoint::read(&checkpoint::path_in(&dir.0)).unwrap();
    assert_eq!(c.done, n / 2);
    let (resumed, _) = Run::new(ctx, &s)
        .transfer(tr)
        .resume(Some(c))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    same(
        &whole,
        &resumed,
        &format!("{algorithm} resumed at {}", n / 2),
    );
}

#[test]
fn sgim_pb_resumes_bit_for_bit() {
    resumes_identically("SGIM-PB", 600, 250, 3);
}

#[test]
fn sgim_acts_resumes_bit_for_bit() {
    resumes_identically("SGIM-ACTS", 600, 300, 4);
}

#[test]
fn im_pb_resumes_bit_for_bit() {
    resumes_identically("IM-PB", 600, 317, 5);
}

#[test]
fn sgim_tl_with_a_transfer_resumes_bit_for_bit() {
    resumes_identically("SGIM-TL", 600, 199, 6);
}

#[test]
fn the_teachers_baseline_resumes_bit_for_bit() {
    resumes_identically("Teachers", 200, 150, 7);
}

/// Spaced by a share of the iterations done, a run writes its checkpoints where
/// [`CheckpointConfig::due`] says, and one of them resumed ends as the uninterrupted run.
#[test]
fn checkpoints_spaced_by_a_share_of_the_iterations_done() {
    let s = spec("SGIM-PB", 500, 8);
    let whole = Run::new(context(), &s).execute().unwrap().output;
    let dir = Scratch::new("share");
    let cfg = CheckpointConfig {
        share: 0.25,
        ..config(&dir.0, 50)
    };
    // After 50, 100, 150, 200, 267, 356 and 475 iterations: 475 - 356 >= 0.25 * 475.
    let (part, stats) = Run::new(context(), &s)
        .hook(&mut |_, it| it < 480)
        .checkpoints(Some(&cfg))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    assert_eq!(part.iterations, 480);
    assert_eq!(stats.written, 8, "7 due, and one when stopped");
    let c = checkpoint::read(&checkpoint::path_in(&dir.0)).unwrap();
    assert_eq!(c.done, 480);
    let resumed = Run::new(context(), &s)
        .resume(Some(c))
        .execute()
        .unwrap()
        .output;
    same(&whole, &resumed, "resumed at 480");
}

/// A checkpoint of SGIM-PB, seed 1, 400 iterations, stopped at 200.
fn a_checkpoint(dir: &Path) -> PathBuf {
    let s = spec("SGIM-PB", 400, 1);
    Run::new(context(), &s)
        .hook(&mut |_, it| it < 200)
        .checkpoints(Some(&config(dir, 0)))
        .execute()
        .map(|f| (f.output, f.checkpoints))
        .unwrap();
    checkpoint::path_in(dir)
}

fn resume_err(s: &RunSpec, tr: Option<&[ProcedureRecord]>, file: &Path) -> String {
    let c = checkpoint::read(file).unwrap();
    match Run::new(context(), s)
        .transfer(tr)
        .resume(Some(c))
        .execute()
        .map(|f| (f.output, f.checkpoints))
    {
        Ok(_) => panic!("resumed another run's checkpoint"),
        Err(e) => e.to_string(),
    }
}

/// A checkpoint of format version 3 (the same payload, summed by FNV-1a 64) resumes: a run
/// checkpointed before version 4 goes on.
#[test]
fn a_version_3_checkpoint_resumes() {
    let dir = Scratch::new("version-3");
    let file = a_checkpoint(&dir.0);
    let mut bytes = std::fs::read(&file).unwrap();
    assert_eq!(bytes[8..12], 4u32.to_le_bytes(), "written as version 4");
    let fnv = common::fingerprint::fnv1a(&bytes[28..]);
    bytes[8..12].copy_from_slice(&3u32.to_le_bytes());
    bytes[20..28].copy_from_slice(&fnv.to_le_bytes());
    std::fs::write(&file, &bytes).unwrap();
    let c = checkpoint::read(&file).unwrap();
    assert_eq!(c.done, 200);
    let s = spec("SGIM-PB", 400, 1);
    let whole = Run::new(context(), &s).execute().unwrap().output;
    let resumed = Run::new(context(), &s)
        .resume(Some(c))
        .execute()
        .unwrap()
        .output;
    same(&whole, &resumed, "resumed from version 3");
}

/// A checkpoint written by format version 3's code still reads: the fixture is SGIM-PB, seed 1,
/// 400 iterations, stopped at 200 (`a_checkpoint`'s run), written at 5f0e57a. Its run is not
/// resumed here, since any change to a setup file makes it another run's.
#[test]
fn a_checkpoint_written_by_version_3_reads() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/checkpoint-v3.bin");
    let bytes = std::fs::read(&file).unwrap();
    assert_eq!(bytes[8..12], 3u32.to_le_bytes(), "a version 3 file");
    let c = checkpoint::read(&file).unwrap();
    assert_eq!(
        (c.done, c.identity.seed, c.identity.iterations),
        (200, 1, 400)
    );
    assert_eq!(c.identity.algorithm, "SGIM-PB");
    assert_eq!(c.arg("note"), Some("kept"));
    assert_eq!(c.bytes, bytes.len() as u64);
}

/// A run stopped at iteration 100 whose checkpoint into `dir` cannot be written: it fails, with
/// an error that says so.
fn failed_write(dir: &Path) {
    let s = spec("SGIM-PB", 400, 1);
    let e = match Run::new(context(), &s)
        .hook(&mut |_, it| it < 100)
        .checkpoints(Some(&config(dir, 0)))
        .execute()
    {
        Ok(_) => panic!("a checkpoint was written where it cannot be"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("cannot write the checkpoint"), "{e}");
}

/// A checkpoint that cannot be written stops the run with an error that says so, and the one
/// before is kept as it was.
#[test]
fn a_checkpoint_that_cannot_be_written_keeps_the_one_before() {
    let dir = Scratch::new("unwritable");
    let file = a_checkpoint(&dir.0);
    let before = std::fs::read(&file).unwrap();
    // The temporary file's place taken by a folder.
    std::fs::create_dir(dir.0.join("checkpoint.bin.tmp")).unwrap();
    failed_write(&dir.0);
    assert_eq!(std::fs::read(&file).unwrap(), before);
}

/// A checkpoint written whole but not renamed into place (its place a folder that holds a file)
/// leaves no temporary file behind.
#[test]
fn a_failed_write_leaves_no_temporary_file() {
    let dir = Scratch::new("unrenamed");
    let blocker = checkpoint::path_in(&dir.0);
    std::fs::create_dir(&blocker).unwrap();
    std::fs::write(blocker.join("kept"), b"x").unwrap();
    failed_write(&dir.0);
    assert!(
        !dir.0.join("checkpoint.bin.tmp").exists(),
        "the temporary file is left"
    );
    assert!(blocker.join("kept").exists());
}

#[test]
fn a_checkpoint_of_another_run_is_refused() {
    let dir = Scratch::new("other");
    let file = a_checkpoint(&dir.0);
    let e = resume_err(&spec("SGIM-PB", 400, 2), None, &file);
    assert!(
        e.contains("another run: its seed is 1, this run's is 2"),
        "{e}"
    );
    let e = resume_err(&spec("SGIM-ACTS", 400, 1), None, &file);
    assert!(e.contains("its algorithm is SGIM-PB"), "{e}");
    let e = resume_err(&spec("SGIM-PB", 500, 1), None, &file);
    assert!(e.contains("its iterations is 400"), "{e}");
    let mut other = spec("SGIM-PB", 400, 1);
    other.algorithm.params.k = 6;
    let e = resume_err(&other, None, &file);
    assert!(e.contains("algorithm's configuration"), "{e}");
    let e = resume_err(&spec("SGIM-TL", 400, 1), Some(transfer()), &file);
    assert!(e.contains("algorithm"), "{e}");
}

#[test]
fn a_corrupt_or_truncated_checkpoint_is_refused_cleanly() {
    let dir = Scratch::new("corrupt");
    let file = a_checkpoint(&dir.0);
    let bytes = std::fs::read(&file).unwrap();
    let bad = dir.0.join("bad.bin");
    let err = |b: &[u8]| {
        std::fs::write(&bad, b).unwrap();
        checkpoint::read(&bad).unwrap_err()
    };
    assert!(matches!(
        err(&bytes[..bytes.len() / 2]),
        CheckpointError::Truncated { .. }
    ));
    assert!(matches!(
        err(&bytes[..20]),
        CheckpointError::Truncated { .. }
    ));
    for at in [40, bytes.len() / 3, bytes.len() - 1] {
        let mut b = bytes.clone();
        b[at] ^= 0x10;
        let e = err(&b);
        assert!(
            e.to_string().contains("corrupt checkpoint: its checksum"),
            "{e}"
        );
    }
    let mut b = bytes.clone();
    b.push(0);
    assert!(err(&b).to_string().contains("after the payload's end"));
    assert!(err(b"not a checkpoint at all")
        .to_string()
        .contains("not an sgim checkpoint"));
    let e = checkpoint::read(&dir.0.join("none.bin")).unwrap_err();
    assert!(e.to_string().contains("cannot read the checkpoint"), "{e}");
    // Every truncation of the header and of the body is an error, never a panic.
    for len in (0..bytes.len()).step_by(bytes.len() / 97 + 1) {
        assert!(checkpoint::decode(&bad, &bytes[..len]).is_err());
    }
}
