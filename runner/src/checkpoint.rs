//! Checkpoints: a run's whole state in one file, so that a run stopped (or killed) goes on from
//! where it was and ends with the files an uninterrupted run of the same seed writes, byte for
//! byte.
//!
//! A checkpoint holds the learner's iteration, random generator, counters, memory (every action,
//! record and procedure, and the points of every index: the kd-trees are rebuilt at load by
//! inserting the points again in the same order, which gives the same trees) and interest map
//! (regions, points and running sums as they are), and the run's evaluation and execution rows,
//! its choices and the evaluation's own generator. What the run is given again at resume (the
//! setup, its world and teachers, the algorithm, the testbench, a transferred dataset) is not
//! stored: [`RunIdentity`] fingerprints it, and a checkpoint of another run is refused.
//!
//! The file (`checkpoint.bin` in the run's folder): the 8 bytes `SGIMCKPT`, the format version
//! (u32, little endian), the payload's length (u64 LE), its checksum (u64 LE: the CRC-32 of the
//! payload since version 4, its FNV-1a 64 in version 3, which is still read), then the payload,
//! bincode 2 (standard configuration) of serde. A truncated or corrupt file is an error
//! that says so, and what a file holds is checked before it is used (indexes within their lists,
//! dimensions, finite values, well-formed region trees): a bad file never panics.
//!
//! Writing is atomic: the payload goes to `checkpoint.bin.tmp` in the same folder, which is
//! fsynced, renamed over `checkpoint.bin`, and the folder fsynced, so that a kill at any moment
//! leaves the previous checkpoint or the new one. The payload is encoded straight into the file,
//! its checksum computed on the way, and the header written last: a checkpoint costs no copy of
//! itself in memory (a 250,000-iteration SGIM-PB run's is 300 MB).

use crate::context::{RunContext, RunRows, RunSpec};
use agents::evaluation::MeanErrors;
use agents::learner::{LearnerState, LearnerStateRef};
use agents::{Learner, ProcedureRecord, StateError};
use common::fingerprint::{fnv1a, Fnv};
use common::{RngState, Space};
use serde::{Deserialize, Serialize};
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Bumped whenever the file's layout, or what the learner makes of it, changes (2: the run's
/// `evaluate_at`, and a memory that stores no duplicate record; 3: teacher refusals in the
/// learner's counters and the unanswered teacher in choices, issue 15; 4: the payload's checksum
/// a CRC-32, where FNV-1a, a byte at a time, took a fifth of a 250,000-iteration run).
pub const FORMAT_VERSION: u32 = 4;
/// The oldest version read: version 3's payload is version 4's, only its checksum differs.
pub const OLDEST_READ: u32 = 3;
/// The checkpoint's name in a run's folder.
pub const FILE_NAME: &str = "checkpoint.bin";
const MAGIC: [u8; 8] = *b"SGIMCKPT";
/// The header's bytes: magic, format version, the payload's length, its checksum.
pub const HEADER: usize = 8 + 4 + 8 + 8;

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("{path}: cannot read the checkpoint: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot write the checkpoint: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an sgim checkpoint (it does not start with SGIMCKPT)")]
    NotACheckpoint { path: PathBuf },
    #[error(
        "{path}: checkpoint format version {found}; this sgim reads versions {OLDEST_READ} to \
         {FORMAT_VERSION}"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: truncated checkpoint ({found} bytes, {expected} expected)")]
    Truncated {
        path: PathBuf,
        found: u64,
        expected: u64,
    },
    #[error("{path}: corrupt checkpoint: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("the checkpoint is of another run: its {field} is {found}, this run's is {expected}")]
    OtherRun {
        field: &'static str,
        found: String,
        expected: String,
    },
    #[error("the checkpoint does not fit this run's learner: {0}")]
    Unfit(#[from] StateError),
    #[error("encoding the checkpoint: {0}")]
    Encode(String),
}

/// What makes a run the run it is, besides its seed: a checkpoint is only resumed by the run
/// it was written by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    pub setup: String,
    /// Fingerprint of the setup file's parsed contents.
    pub setup_hash: u64,
    pub algorithm: String,
    /// Fingerprint of the algorithm's whole configuration (parameters, teachers, costs).
    pub algorithm_hash: u64,
    pub run: usize,
    pub seed: u64,
    pub iterations: usize,
    pub evaluate_every: usize,
    pub evaluate_at: Vec<usize>,
    pub execution_sample: usize,
    pub transferred: usize,
    /// Fingerprint of the transferred dataset (0 without one).
    pub transfer_hash: u64,
    /// The learner's strategies, in order (a fleet agent's include its extra teachers).
    pub strategies: Vec<String>,
}

fn json_hash<T: Serialize>(v: &T) -> u64 {
    fnv1a(&serde_json::to_vec(v).unwrap_or_default())
}

impl RunIdentity {
    /// This run's identity; `learner` is its fresh learner.
    pub fn of(
        ctx: &RunContext,
        spec: &RunSpec,
        transfer: Option<&[ProcedureRecord]>,
        learner: &Learner,
    ) -> RunIdentity {
        let transfer_hash = transfer.map_or(0, |records| {
            let h = records.iter().fold(Fnv::new(), |h: Fnv, r| {
                let mut h = h.u64(r.len as u64);
                for (s, g) in r.procedure.spaces.iter().zip(&r.procedure.subgoals) {
                    h = h.u64(s.index() as u64).f64s(g);
                }
                for (s, o) in r.outcomes.iter() {
                    h = h.u64(s.index() as u64).f64s(o.as_slice());
                }
                h
            });
            h.finish()
        });
        RunIdentity {
            setup: ctx.setup.name.clone(),
            setup_hash: json_hash(&ctx.setup.config),
            algorithm: spec.algorithm.name.clone(),
            algorithm_hash: json_hash(&spec.algorithm),
            run: spec.run,
            seed: spec.seed,
            iterations: spec.iterations,
            evaluate_every: spec.evaluate_every,
            evaluate_at: spec.evaluate_at.clone(),
            execution_sample: spec.execution_sample,
            transferred: transfer.map_or(0, |t| t.len()),
            transfer_hash,
            strategies: learner
                .strategies()
                .iter()
                .map(|s| s.name.clone())
                .collect(),
        }
    }

    /// Refuses, naming the first field that differs, unless `this_run` is the run that wrote
    /// the checkpoint of identity `self`.
    pub fn check(&self, this_run: &RunIdentity) -> Result<(), CheckpointError> {
        let differs = |field: &'static str, found: String, expected: String| {
            Err(CheckpointError::OtherRun {
                field,
                found,
                expected,
            })
        };
        let (a, b) = (self, this_run);
        if a.setup != b.setup {
            return differs("setup", a.setup.clone(), b.setup.clone());
        }
        if a.setup_hash != b.setup_hash {
            return differs(
                "setup file's contents",
                format!("{:016x}", a.setup_hash),
                format!("{:016x} (the setup file changed)", b.setup_hash),
            );
        }
        if a.algorithm != b.algorithm {
            return differs("algorithm", a.algorithm.clone(), b.algorithm.clone());
        }
        if a.algorithm_hash != b.algorithm_hash {
            return differs(
                "algorithm's configuration",
                format!("{:016x}", a.algorithm_hash),
                format!(
                    "{:016x} (its parameters or costs changed)",
                    b.algorithm_hash
                ),
            );
        }
        let nums = [
            ("seed", a.seed, b.seed),
            ("run", a.run as u64, b.run as u64),
            ("iterations", a.iterations as u64, b.iterations as u64),
            (
                "evaluate_every",
                a.evaluate_every as u64,
                b.evaluate_every as u64,
            ),
            (
                "execution_sample",
                a.execution_sample as u64,
                b.execution_sample as u64,
            ),
            (
                "number of transferred procedures",
                a.transferred as u64,
                b.transferred as u64,
            ),
        ];
        for (field, x, y) in nums {
            if x != y {
                return differs(field, x.to_string(), y.to_string());
            }
        }
        if a.evaluate_at != b.evaluate_at {
            return differs(
                "evaluate_at",
                format!("{:?}", a.evaluate_at),
                format!("{:?}", b.evaluate_at),
            );
        }
        if a.transfer_hash != b.transfer_hash {
            return differs(
                "transferred dataset",
                format!("{:016x}", a.transfer_hash),
                format!("{:016x} (another dataset)", b.transfer_hash),
            );
        }
        if a.strategies != b.strategies {
            return differs("strategies", a.strategies.join(","), b.strategies.join(","));
        }
        Ok(())
    }
}

#[derive(Serialize)]
struct ErrorsRef<'a> {
    all: f64,
    per_space: &'a [(Space, f64)],
}

#[derive(Deserialize)]
struct ErrorsRepr {
    all: f64,
    per_space: Vec<(Space, f64)>,
}

fn errors_ref(rows: &[(usize, MeanErrors)]) -> Vec<(usize, ErrorsRef<'_>)> {
    rows.iter()
        .map(|(it, e)| {
            (
                *it,
                ErrorsRef {
                    all: e.all,
                    per_space: &e.per_space,
                },
            )
        })
        .collect()
}

fn errors_owned(rows: Vec<(usize, ErrorsRepr)>) -> Vec<(usize, MeanErrors)> {
    rows.into_iter()
        .map(|(it, e)| {
            (
                it,
                MeanErrors {
                    all: e.all,
                    per_space: e.per_space,
                },
            )
        })
        .collect()
}

/// The payload as written (borrowing the run's state)...
#[derive(Serialize)]
struct PayloadRef<'a> {
    identity: &'a RunIdentity,
    args: &'a [(String, String)],
    done: usize,
    learner: LearnerStateRef<'a>,
    evaluations: Vec<(usize, ErrorsRef<'a>)>,
    executions: Vec<(usize, ErrorsRef<'a>)>,
    choices: &'a [crate::context::ChoiceRow],
    eval_rng: RngState,
}

/// ...and as read: the same fields in the same order.
#[derive(Deserialize)]
struct Payload {
    identity: RunIdentity,
    args: Vec<(String, String)>,
    done: usize,
    learner: LearnerState,
    evaluations: Vec<(usize, ErrorsRepr)>,
    executions: Vec<(usize, ErrorsRepr)>,
    choices: Vec<crate::context::ChoiceRow>,
    eval_rng: RngState,
}

/// A checkpoint read from its file.
pub struct Checkpoint {
    /// The run that wrote it.
    pub identity: RunIdentity,
    /// What the caller stored with it (`sgim run` keeps its flags here), in its order.
    pub args: Vec<(String, String)>,
    /// Iterations done.
    pub done: usize,
    /// The file's size.
    pub bytes: u64,
    pub(crate) learner: LearnerState,
    pub(crate) rows: RunRows,
}

impl std::fmt::Debug for Checkpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Checkpoint")
            .field("identity", &self.identity)
            .field("args", &self.args)
            .field("done", &self.done)
            .field("bytes", &self.bytes)
            .finish_non_exhaustive()
    }
}

impl Checkpoint {
    /// The value of a stored argument.
    pub fn arg(&self, name: &str) -> Option<&str> {
        self.args
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }
}

/// The checkpoint file of a run's folder.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

/// How much of the payload is encoded before it is summed and written.
const WRITE_BUFFER: usize = 1 << 20;

/// A writer that keeps the CRC-32 of what it passes on.
struct Summing<W> {
    inner: W,
    crc: crc32fast::Hasher,
}

impl<W> Summing<W> {
    fn new(inner: W) -> Self {
        Summing {
            inner,
            crc: crc32fast::Hasher::new(),
        }
    }
}

impl<W: Write> Write for Summing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// A file's header: the magic, `version`, and the payload's length and checksum.
fn header(version: u32, len: u64, sum: u64) -> Vec<u8> {
    let mut h = Vec::with_capacity(HEADER);
    h.extend_from_slice(&MAGIC);
    h.extend_from_slice(&version.to_le_bytes());
    h.extend_from_slice(&len.to_le_bytes());
    h.extend_from_slice(&sum.to_le_bytes());
    h
}

/// `payload` as a checkpoint file of this version: its header, then it. For tools that make
/// files of payloads of their own (the fuzz job's mutated payloads).
pub fn framed(payload: &[u8]) -> Vec<u8> {
    let mut file = header(
        FORMAT_VERSION,
        payload.len() as u64,
        checksum(FORMAT_VERSION, payload),
    );
    file.extend_from_slice(payload);
    file
}

/// The payload's checksum as a file of `version` stores it.
fn checksum(version: u32, payload: &[u8]) -> u64 {
    if version == 3 {
        fnv1a(payload)
    } else {
        u64::from(crc32fast::hash(payload))
    }
}

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
}

/// Writes a checkpoint atomically to `path` (see the module's doc); returns its size in bytes.
pub(crate) fn write(
    path: &Path,
    identity: &RunIdentity,
    args: &[(String, String)],
    learner: &Learner,
    rows: &RunRows,
    done: usize,
) -> Result<u64, CheckpointError> {
    let payload = PayloadRef {
        identity,
        args,
        done,
        learner: learner.state(),
        evaluations: errors_ref(&rows.evaluations),
        executions: errors_ref(&rows.executions),
        choices: &rows.choices,
        eval_rng: RngState::of(&rows.eval_rng),
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let err = |source| CheckpointError::Write {
        path: path.to_path_buf(),
        source,
    };
    // Written to the temporary file and renamed over the checkpoint; if any of it fails, the
    // temporary file is removed (the previous checkpoint is untouched either way).
    let written = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(err)?;
        // The header's place, filled once the payload's length and checksum are known.
        f.write_all(&[0; HEADER]).map_err(err)?;
        // Buffered before the checksum, so that it sums large blocks, not bincode's small writes.
        let mut out = std::io::BufWriter::with_capacity(WRITE_BUFFER, Summing::new(f));
        let len = bincode::serde::encode_into_std_write(&payload, &mut out, bincode_config())
            .map_err(|e| match e {
                bincode::error::EncodeError::Io { inner, .. } => err(inner),
                e => CheckpointError::Encode(e.to_string()),
            })?;
        let Summing { inner: mut f, crc } = out.into_inner().map_err(|e| err(e.into_error()))?;
        let header = header(FORMAT_VERSION, len as u64, u64::from(crc.finalize()));
        f.seek(std::io::SeekFrom::Start(0)).map_err(err)?;
        f.write_all(&header).map_err(err)?;
        f.sync_all().map_err(err)?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(err)?;
        Ok(len)
    })();
    let len = match written {
        Ok(len) => len,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(err)?;
    Ok((HEADER + len) as u64)
}

/// The payload decoded with a limit on what its values may claim. bincode allocates a string's
/// bytes as its length says before reading them: a corrupt length (one the checksum did not
/// catch, or a crafted file) would abort the process on a failed allocation. Every decoded
/// value of the payload claims at most 8 bytes of memory a byte of input (a one-byte varint of
/// a u64; a u128 would claim 16, and the payload has none), so a legitimate payload never
/// claims more than 8 times its length. The limit is a constant of bincode's configuration,
/// hence powers of two, the least at or above that: a corrupt length is refused before
/// anything is allocated for it once it claims more than 16 times the payload's length.
fn decode_payload(body: &[u8]) -> Result<(Payload, usize), bincode::error::DecodeError> {
    let need = body.len().saturating_mul(8);
    macro_rules! the_least_of {
        ($($limit:expr),*) => {
            $(
                if need <= $limit {
                    let config = bincode::config::standard().with_limit::<{ $limit }>();
                    return bincode::serde::decode_from_slice(body, config);
                }
            )*
        };
    }
    the_least_of!(
        1 << 20,
        1 << 21,
        1 << 22,
        1 << 23,
        1 << 24,
        1 << 25,
        1 << 26,
        1 << 27,
        1 << 28,
        1 << 29,
        1 << 30,
        1 << 31
    );
    #[cfg(target_pointer_width = "64")]
    the_least_of!(
        1 << 32,
        1 << 33,
        1 << 34,
        1 << 35,
        1 << 36,
        1 << 37,
        1 << 38,
        1 << 39,
        1 << 40
    );
    // A payload of over 128 GiB, read whole into memory before this: no limit.
    bincode::serde::decode_from_slice(body, bincode_config())
}

/// Reads and checks a checkpoint file.
pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode(path, &bytes)
}

/// A checkpoint from its bytes (`path` names it in errors).
pub fn decode(path: &Path, bytes: &[u8]) -> Result<Checkpoint, CheckpointError> {
    let path_buf = || path.to_path_buf();
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path_buf(),
        reason,
    };
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(CheckpointError::NotACheckpoint { path: path_buf() });
    }
    if bytes.len() < HEADER {
        return Err(CheckpointError::Truncated {
            path: path_buf(),
            found: bytes.len() as u64,
            expected: HEADER as u64,
        });
    }
    let word = |at: usize| -> u64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[at..at + 8]);
        u64::from_le_bytes(b)
    };
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if !(OLDEST_READ..=FORMAT_VERSION).contains(&version) {
        return Err(CheckpointError::Version {
            path: path_buf(),
            found: version,
        });
    }
    let (len, sum) = (word(12), word(20));
    let body = &bytes[HEADER..];
    if (body.len() as u64) < len {
        return Err(CheckpointError::Truncated {
            path: path_buf(),
            found: bytes.len() as u64,
            expected: HEADER as u64 + len,
        });
    }
    if body.len() as u64 > len {
        return Err(corrupt(format!(
            "{} bytes after the payload's end",
            body.len() as u64 - len
        )));
    }
    if checksum(version, body) != sum {
        return Err(corrupt("its checksum does not match its contents".into()));
    }
    let (p, used) = decode_payload(body).map_err(|e| match e {
        bincode::error::DecodeError::LimitExceeded => corrupt(
            "cannot decode it: a length in it claims more memory than its size allows".into(),
        ),
        e => corrupt(format!("cannot decode it: {e}")),
    })?;
    if used != body.len() {
        return Err(corrupt(format!(
            "{} bytes left undecoded",
            body.len() - used
        )));
    }
    if p.done != p.learner.iteration() || p.done > p.identity.iterations {
        return Err(corrupt(format!(
            "it says {} iterations are done, its learner {} (of {})",
            p.done,
            p.learner.iteration(),
            p.identity.iterations
        )));
    }
    if p.evaluations.is_empty() || p.evaluations.len() != p.executions.len() {
        return Err(corrupt("its evaluation rows are incomplete".into()));
    }
    if p.choices.iter().any(|c| c.0 >= p.done) {
        return Err(corrupt("a choice is later than its iterations done".into()));
    }
    Ok(Checkpoint {
        identity: p.identity,
        args: p.args,
        done: p.done,
        bytes: bytes.len() as u64,
        learner: p.learner,
        rows: RunRows {
            evaluations: errors_owned(p.evaluations),
            executions: errors_owned(p.executions),
            choices: p.choices,
            eval_rng: p.eval_rng.to_rng(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_headers_are_refused_with_what_is_wrong() {
        let p = Path::new("x/checkpoint.bin");
        let e = |b: &[u8]| decode(p, b).unwrap_err().to_string();
        assert!(e(b"").contains("not an sgim checkpoint"));
        assert!(e(b"PK\x03\x04whatever").contains("not an sgim checkpoint"));
        assert!(e(b"SGIMCKPT\x01\x00").contains("truncated"));
        let mut h = MAGIC.to_vec();
        h.extend_from_slice(&7u32.to_le_bytes());
        h.extend_from_slice(&[0; 16]);
        assert!(e(&h).contains("format version 7"));
        let mut h = header(FORMAT_VERSION, 100, 0);
        h.extend_from_slice(&[1, 2, 3]);
        assert!(e(&h).contains("truncated checkpoint (31 bytes, 128 expected)"));
        // Each version with its own checksum, the other's refused.
        let with_sum = |version: u32, sum: u64| {
            let mut h = header(version, 3, sum);
            h.extend_from_slice(&[1, 2, 3]);
            e(&h)
        };
        let fnv = fnv1a(&[1, 2, 3]);
        let crc = u64::from(crc32fast::hash(&[1, 2, 3]));
        assert!(with_sum(4, crc).contains("cannot decode it"));
        assert!(with_sum(3, fnv).contains("cannot decode it"));
        assert!(with_sum(4, fnv).contains("checksum"));
        assert!(with_sum(3, crc).contains("checksum"));
        assert!(with_sum(2, fnv).contains("format version 2; this sgim reads versions 3 to 4"));
        // A payload whose first string (the setup's name) claims 2^60 bytes: refused, not an
        // abort on allocating them.
        let mut payload = vec![0xfd];
        payload.extend_from_slice(&(1u64 << 60).to_le_bytes());
        payload.extend_from_slice(b"simulation");
        let h = framed(&payload);
        assert!(
            e(&h).contains("a length in it claims more memory than its size allows"),
            "{}",
            e(&h)
        );
        let mut h = header(FORMAT_VERSION, 3, crc);
        h.extend_from_slice(&[1, 2, 4]);
        assert!(e(&h).contains("checksum"));
    }
}
