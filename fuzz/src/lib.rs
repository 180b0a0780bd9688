//! A fuzz harness that needs no nightly toolchain: every target (one decoder) is fed, for a
//! bounded time, inputs mutated from valid seeds by a seeded generator (bit flips, interesting
//! bytes, truncation, deletion, duplication, splicing of seeds, huge lengths, NaN and infinite
//! numbers, in binary and in text, and inputs over the decoder's size limit). Each case is run
//! under `catch_unwind`; the figures are counted per target and printed as a table.
//!
//! The targets are `benches/fuzz.rs`: `cargo bench -p fuzz --bench fuzz -- --seconds N`.

use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// A decoder run on one input: Ok if accepted, Err(message) if refused.
pub type Decode = Box<dyn FnMut(&[u8]) -> Result<(), String>>;
/// A decoder run on an input of this many bytes, made without holding it in memory.
pub type DecodeSized = Box<dyn FnMut(usize) -> Result<(), String>>;

/// One decoder under test.
pub struct Target {
    pub name: &'static str,
    /// Valid inputs (each should be accepted).
    pub seeds: Vec<Vec<u8>>,
    /// The decoder's documented size limit, if it has one: some cases go just over it.
    pub limit: Option<usize>,
    /// Whether inputs are text (numbers are then replaced by NaN, inf, 1e999... as words).
    pub text: bool,
    /// Decodes one input: Ok if accepted, Err(message) if refused.
    pub run: Decode,
    /// Decodes an input of this many bytes, over the limit, made without holding it in memory
    /// (a sparse file); None: the over-limit input is made by padding a mutated seed.
    pub oversize: Option<DecodeSized>,
}

/// What one target did.
#[derive(Debug, Clone, Default)]
pub struct Figures {
    pub name: String,
    pub cases: u64,
    pub refused: u64,
    pub accepted: u64,
    pub panics: u64,
    pub seconds: f64,
    /// The slowest case, in milliseconds.
    pub slowest_ms: f64,
    /// Seeds refused (each seed should be accepted: a refused seed is a broken target).
    pub seeds_refused: u64,
    /// The first panic's message and the input's length.
    pub first_panic: Option<String>,
    /// The first panicking input itself (when it was held in memory), to keep as a regression
    /// case (`--save-panics DIR`).
    pub first_panic_input: Option<Vec<u8>>,
}

const INTERESTING_BYTES: &[u8] = &[
    0, 1, 0x7f, 0x80, 0xff, b'"', b'[', b']', b'{', b'}', b'=', b',', b'\n', b'-', b'.', b'e',
    b'<', b'>', b'/', b'\\', b'#', b':',
];
const TEXT_NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e999",
    "-1e999",
    "1e308",
    "-0",
    "0",
    "18446744073709551616",
    "99999999999999999999999",
    "-9223372036854775809",
    "4294967296",
    "1e-400",
    "0x7fffffff",
];
const HUGE: &[u64] = &[
    u64::MAX,
    u64::MAX / 2,
    u32::MAX as u64,
    i32::MAX as u64,
    1 << 40,
    1 << 20,
    0,
];

/// The mutator: a seeded generator of inputs from seeds.
pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    pub fn new(seed: u64) -> Mutator {
        Mutator {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The size of an input over `limit` (by 1 to 64 bytes) about once in 500 cases.
    pub fn oversize(&mut self, limit: Option<usize>) -> Option<usize> {
        let l = limit?;
        self.rng
            .random_ratio(1, 500)
            .then(|| l + self.rng.random_range(1..=64))
    }

    /// A mutated input: one to four mutations stacked on a seed.
    pub fn mutate(&mut self, seeds: &[Vec<u8>], text: bool) -> Vec<u8> {
        let r = &mut self.rng;
        let mut v = seeds.choose(r).cloned().unwrap_or_default();
        for _ in 0..r.random_range(1..=4) {
            Self::one(r, &mut v, seeds, text);
        }
        v
    }

    fn one(r: &mut ChaCha8Rng, v: &mut Vec<u8>, seeds: &[Vec<u8>], text: bool) {
        if v.is_empty() {
            v.push(r.random());
            return;
        }
        let n = v.len();
        let at = r.random_range(0..n);
        match r.random_range(0..11) {
            0 => v[at] ^= 1 << r.random_range(0..8),
            1 => v[at] = *INTERESTING_BYTES.choose(r).unwrap(),
            2 => v.truncate(at),
            3 => {
                let end = (at + r.random_range(1..=16.min(n - at))).min(n);
                v.drain(at..end);
            }
            4 => {
                let len = r.random_range(1..=64.min(n - at));
                let chunk = v[at..at + len].to_vec();
                let to = r.random_range(0..=v.len());
                v.splice(to..to, chunk);
            }
            5 => {
                // Splice: this input's head, another seed's tail.
                let other = seeds.choose(r).unwrap();
                if !other.is_empty() {
                    let from = r.random_range(0..other.len());
                    v.truncate(at);
                    v.extend_from_slice(&other[from..]);
                }
            }
            6 => {
                // A huge length or count, 4 or 8 bytes little endian.
                let x = *HUGE.choose(r).unwrap();
                let bytes = x.to_le_bytes();
                let w = if r.random() { 8 } else { 4 };
                for (i, b) in bytes[..w].iter().enumerate() {
                    if at + i < v.len() {
                        v[at + i] = *b;
                    }
                }
            }
            7 => {
                // A NaN or infinite f64 at an 8-aligned offset or anywhere.
                let x = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, -0.0]
                    .choose(r)
                    .unwrap()
                    .to_le_bytes();
                let at = if r.random() { at & !7 } else { at };
                for (i, b) in x.iter().enumerate() {
                    if at + i < v.len() {
                        v[at + i] = *b;
                    }
                }
            }
            8 if text => {
                // A number of the text replaced by a word: nan, inf, 1e999, 2^64...
                let starts: Vec<usize> = (0..n)
                    .filter(|&i| {
                        v[i].is_ascii_digit() && (i == 0 || !v[i - 1].is_ascii_alphanumeric())
                    })
                    .collect();
                if let Some(&s) = starts.choose(r) {
                    let mut e = s;
                    while e < n && (v[e].is_ascii_digit() || matches!(v[e], b'.' | b'e' | b'-')) {
                        e += 1;
                    }
                    let word = TEXT_NUMBERS.choose(r).unwrap().as_bytes().to_vec();
                    v.splice(s..e, word);
                }
            }
            9 if text => {
                // A line repeated (duplicate keys, longer arrays) or dropped.
                let lines: Vec<usize> = std::iter::once(0)
                    .chain((0..n).filter(|&i| v[i] == b'\n').map(|i| i + 1))
                    .filter(|&i| i < n)
                    .collect();
                let s = *lines.choose(r).unwrap();
                let e = v[s..]
                    .iter()
                    .position(|&b| b == b'\n')
                    .map_or(n, |p| s + p + 1);
                let line = v[s..e].to_vec();
                if r.random() {
                    v.splice(s..s, line);
                } else {
                    v.drain(s..e);
                }
            }
            _ => {
                let b: u8 = r.random();
                v.insert(at, b);
            }
        }
    }
}

static LAST_PANIC: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

/// Silences panic messages (they are counted) but keeps the last one's location for the table.
pub fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let at = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        *LAST_PANIC.lock().unwrap_or_else(|p| p.into_inner()) = Some(at);
    }));
}

enum Input {
    Bytes(Vec<u8>),
    Size(usize),
}

/// Runs one target for `budget` (at least `min_cases` cases), seeds first.
pub fn run(target: &mut Target, budget: Duration, min_cases: u64, seed: u64) -> Figures {
    let mut f = Figures {
        name: target.name.to_string(),
        ..Default::default()
    };
    let mut m = Mutator::new(seed);
    let start = Instant::now();
    let seeds = target.seeds.clone();
    let (limit, text, sparse) = (target.limit, target.text, target.oversize.is_some());
    let mut case = |input: Input, f: &mut Figures| -> bool {
        let t = Instant::now();
        let len = match &input {
            Input::Bytes(b) => b.len(),
            Input::Size(n) => *n,
        };
        let r = catch_unwind(AssertUnwindSafe(|| match &input {
            Input::Bytes(b) => (target.run)(b),
            Input::Size(n) => (target.oversize.as_mut().unwrap())(*n),
        }));
        f.slowest_ms = f.slowest_ms.max(t.elapsed().as_secs_f64() * 1e3);
        f.cases += 1;
        match r {
            Ok(Ok(())) => {
                f.accepted += 1;
                true
            }
            Ok(Err(_)) => {
                f.refused += 1;
                false
            }
            Err(p) => {
                f.panics += 1;
                if f.first_panic.is_none() {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    let at = LAST_PANIC
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .clone()
                        .unwrap_or_default();
                    f.first_panic = Some(format!("{msg} at {at} (input of {len} bytes)"));
                    if let Input::Bytes(b) = input {
                        f.first_panic_input = Some(b);
                    }
                }
                false
            }
        }
    };
    for s in &seeds {
        if !case(Input::Bytes(s.clone()), &mut f) {
            f.seeds_refused += 1;
        }
    }
    while start.elapsed() < budget || f.cases < min_cases {
        let input = match m.oversize(limit) {
            Some(n) if sparse => Input::Size(n),
            Some(n) => {
                // Padding a text keeps it valid otherwise.
                let mut v = m.mutate(&seeds, text);
                v.resize(n, if text { b' ' } else { 0 });
                Input::Bytes(v)
            }
            None => Input::Bytes(m.mutate(&seeds, text)),
        };
        case(input, &mut f);
    }
    f.seconds = start.elapsed().as_secs_f64();
    f
}

/// The figures as a Markdown table.
pub fn table(all: &[Figures]) -> String {
    let mut s = String::from(
        "| decoder | cases | refused | accepted | panics | seconds | slowest case (ms) |\n|---|---|---|---|---|---|---|\n",
    );
    for f in all {
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} |\n",
            f.name, f.cases, f.refused, f.accepted, f.panics, f.seconds, f.slowest_ms
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_reproducible_and_change_the_input() {
        let seeds = vec![b"x = [1.0, 2.0]\ny = 3\n".to_vec()];
        let a: Vec<_> = (0..50)
            .scan(Mutator::new(7), |m, _| Some(m.mutate(&seeds, true)))
            .collect();
        let b: Vec<_> = (0..50)
            .scan(Mutator::new(7), |m, _| Some(m.mutate(&seeds, true)))
            .collect();
        assert_eq!(a, b);
        assert!(a.iter().filter(|v| **v != seeds[0]).count() > 40);
    }

    #[test]
    fn panics_are_caught_and_counted() {
        let mut t = Target {
            name: "t",
            seeds: vec![vec![1, 2, 3]],
            limit: None,
            text: false,
            run: Box::new(|b| {
                if b.len() > 3 {
                    panic!("long")
                }
                if b == [1, 2, 3] {
                    Ok(())
                } else {
                    Err("no".into())
                }
            }),
            oversize: None,
        };
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let f = run(&mut t, Duration::ZERO, 200, 1);
        std::panic::set_hook(prev);
        assert_eq!(f.cases, 200, "the seed, then mutations up to 200 cases");
        assert_eq!(f.cases, f.refused + f.accepted + f.panics);
        assert!(f.panics > 0 && f.accepted > 0);
        assert_eq!(f.seeds_refused, 0);
    }
}
