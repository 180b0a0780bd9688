//! How a learner's cost grows with what it has learned (issue 19, item 4): the cost of one
//! iteration over the last tenth of the iterations (at least 1,000) before 1,000, 10,000, 25,000,
//! 100,000 and 250,000, and the resident memory per stored record, for SGIM-PB on the simulation
//! setup and goal babbling on the planar arm. No evaluation, no record: the learner's own steps
//! only.
//!
//!     cargo bench -p runner --bench growth [-- --max N] [--only sgim-pb|goal-babbling] [--paired-only]
//!
//! Two figures per window, since this machine is shared:
//! - the median over 25 slices of the window of the wall time per iteration: a slice during
//!   which another process had the core is left out, but so is a rare costly iteration (a tree
//!   rebuilt), which the mean would spread;
//! - the mean CPU time of the thread (`CLOCK_THREAD_CPUTIME_ID`): other processes' time is left
//!   out, rare costly iterations are in. (Linux's `/proc/thread-self/schedstat` is no substitute:
//!   read by the thread itself it lags by up to a scheduler tick, 4 ms here.)
//!
//! A tenth (2,500 iterations before 25,000, 25,000 before 250,000) averages over the
//! strategies' mix as it is at that point. Other tenants still slow the memory: run on one core
//! (`taskset -c 0`), and compare two versions side by side. Prints a table.
//!
//! Then the ratio of issue 19's third target, side by side: this machine's speed drifts by a
//! third within minutes, more than the ratio's margin, and the windows of one run are minutes
//! apart. So two learners of the same seed are grown in one process, one to the window before
//! 25,000 and one to the window before 250,000, and their windows are run in alternate slices
//! ([`PAIRS`] each, a tenth of a second or more; which one goes first alternates too), each
//! slice timed by the thread's CPU clock. Printed: each pair's ratio (the large learner's cost
//! an iteration over the small one's) and the ratio of the sums. The two are grown together (a
//! step of the small one every ten of the large one), and a pair of slices just before the
//! windows is run untimed: a learner left idle runs slowly at first on this virtual machine (it
//! has no swap; perhaps the host's paging). Grown one after the other, the small learner, idle
//! while the large one grew, cost about twice its later slices in its first (261 us an
//! iteration against 117 to 154 in one run), and the first pairs' ratios were 0.8 to 1.2 where
//! the others were 1.3 to 1.8: the ratio looked smaller than it is. The bias left: a slice
//! starts with its learner's memory out of the cache after the other one ran.
//! Measured once in blocks of 50 iterations, the first block after a switch cost the small
//! learner about 20 % more than its others, that is a few per cent of its slice of 500, which
//! makes the ratio look a little smaller than it is (the large learner's memory is mostly out
//! of the cache anyway). Two blocks of one slice differ by more than that: iterations differ
//! (a tree rebuilt, a region split), and so does the machine. `-- --paired-only` prints only
//! this.

use agents::{AlgorithmConfig, Learner};
use common::teacher::Teacher;
use common::Setup;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
/// The `sgim` command's allocator (src/main.rs).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

const CHECKPOINTS: [usize; 5] = [1_000, 10_000, 25_000, 100_000, 250_000];
/// Each checkpoint's window: the last 1/WINDOW_FRACTION of the iterations before it, at least
/// 1,000.
const WINDOW_FRACTION: usize = 10;
/// Slices of a window whose median is the first figure.
const SLICES: usize = 25;
/// The side-by-side ratio: the cost at PAIRED.1 iterations over the cost at PAIRED.0, their
/// windows (the tenth before each) cut into PAIRS slices each, alternated.
const PAIRED: (usize, usize) = (25_000, 250_000);
const PAIRS: usize = 5;

/// Checkpoint `c`'s window: its last tenth of iterations, at least 1,000 (but not past the start).
const fn window(c: usize) -> usize {
    let w = if c / WINDOW_FRACTION > 1_000 {
        c / WINDOW_FRACTION
    } else {
        1_000
    };
    if w < c {
        w
    } else {
        c
    }
}

// Every window is cut into slices of equal length, and starts after the one before ends.
const _: () = {
    let mut i = 0;
    while i < CHECKPOINTS.len() {
        let c = CHECKPOINTS[i];
        assert!(window(c).is_multiple_of(SLICES));
        assert!(i == 0 || c - window(c) >= CHECKPOINTS[i - 1]);
        i += 1;
    }
};

/// Nanoseconds this thread has run on a CPU, or the wall clock since `start` where that clock
/// cannot be read.
fn cpu_ns(start: Instant) -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to write.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0;
    if ok {
        t.tv_sec as f64 * 1e9 + t.tv_nsec as f64
    } else {
        start.elapsed().as_secs_f64() * 1e9
    }
}

fn rss_bytes() -> Option<f64> {
    runner::pages::resident_bytes().map(|b| b as f64)
}

/// What a learner of the bench is made from: its setup, its teachers (built once) and its
/// algorithm.
struct Subject {
    setup: Setup,
    teachers: Vec<Arc<dyn Teacher>>,
    algorithm: AlgorithmConfig,
}

impl Subject {
    fn load(setup: &str, algorithm: &str) -> Self {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let setup = Setup::load(&root.join(setup)).unwrap();
        let teachers = teachers::build_teachers(&setup).unwrap();
        let algorithm = AlgorithmConfig::shipped(algorithm).unwrap();
        Subject {
            setup,
            teachers,
            algorithm,
        }
    }

    /// A new learner, of seed 1.
    fn learner(&self) -> Learner {
        let world = self.setup.world().clone();
        Learner::new(world, self.algorithm.clone(), &self.teachers, None, 1).unwrap()
    }
}

fn grow(name: &str, setup: &str, algorithm: &str, max: usize) {
    let subject = Subject::load(setup, algorithm);
    let base = rss_bytes().unwrap_or(0.0);
    let mut learner = subject.learner();
    let start = Instant::now();
    let mut done = 0;
    for &c in CHECKPOINTS.iter().filter(|&&c| c <= max) {
        let w = window(c);
        while done < c - w {
            learner.step().unwrap();
            done += 1;
        }
        // The window: SLICES slices, the seconds per iteration of each.
        let cpu_start = cpu_ns(start);
        let per_slice = w / SLICES;
        let mut slices: Vec<f64> = (0..SLICES)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..per_slice {
                    learner.step().unwrap();
                }
                t.elapsed().as_secs_f64() / per_slice as f64
            })
            .collect();
        done = c;
        let cpu = (cpu_ns(start) - cpu_start) / 1e3 / w as f64;
        slices.sort_by(f64::total_cmp);
        let median = slices[SLICES / 2] * 1e6;
        let records = learner.memory().records().len().max(1);
        let per_record = rss_bytes().map(|r| (r - base).max(0.0) / records as f64);
        println!(
            "| {name} | {c} | {median:.1} | {cpu:.1} | {records} | {} |",
            per_record.map_or("-".into(), |b| format!("{b:.0}"))
        );
    }
}

/// The ratio of issue 19's third target, side by side (the crate doc): the cost of an iteration
/// in the window before `large` over the cost in the window before `small`.
fn paired(name: &str, setup: &str, algorithm: &str, (small, large): (usize, usize)) {
    let subject = Subject::load(setup, algorithm);
    let start = Instant::now();
    let sizes = [small, large];
    let slices = sizes.map(|c| c / WINDOW_FRACTION / PAIRS);
    // Each grown to a slice before its window (for the untimed pair), both together: a step of
    // the small one every `large / small` of the large one.
    let mut learners = [subject.learner(), subject.learner()];
    let to = [0, 1].map(|k| sizes[k] - sizes[k] / WINDOW_FRACTION - slices[k]);
    let every = large.div_ceil(small);
    for i in 0..to[1].max(to[0] * every) {
        if i < to[1] {
            learners[1].step().unwrap();
        }
        if i % every == 0 && i / every < to[0] {
            learners[0].step().unwrap();
        }
    }
    // Each pair's us an iteration, [small, large]; the first pair untimed.
    let cpu: Vec<[f64; 2]> = (0..=PAIRS)
        .map(|pair| {
            let mut us = [0.0; 2];
            let order = if pair % 2 == 0 { [0, 1] } else { [1, 0] };
            for which in order {
                let t = cpu_ns(start);
                for _ in 0..slices[which] {
                    learners[which].step().unwrap();
                }
                us[which] = (cpu_ns(start) - t) / 1e3 / slices[which] as f64;
            }
            us
        })
        .skip(1)
        .collect();
    let ratios: Vec<String> = cpu.iter().map(|[s, l]| format!("{:.2}", l / s)).collect();
    let mean = |which: usize| cpu.iter().map(|p| p[which]).sum::<f64>() / PAIRS as f64;
    println!(
        "| {name} | {small} and {large}, side by side | {:.1} and {:.1} | {} | {:.2} |",
        mean(0),
        mean(1),
        ratios.join(" / "),
        mean(1) / mean(0)
    );
}

fn main() {
    // As the `sgim` command does: 2 MB pages once the memory is large (runner/src/pages.rs).
    runner::pages::defer_huge_pages().expect("SGIM_HUGE_PAGES_MB");
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.windows(2).find(|w| w[0] == flag).map(|w| w[1].clone());
    let bench = args.iter().any(|a| a == "--bench");
    // `cargo test --benches` runs this without --bench: a short smoke run.
    let max: usize = value("--max")
        .map(|m| m.parse().expect("--max N"))
        .unwrap_or(if bench { 250_000 } else { 1_000 });
    assert!(
        CHECKPOINTS.contains(&max),
        "--max is one of {CHECKPOINTS:?}"
    );
    let only = value("--only");
    let child = args.iter().any(|a| a == "--child");
    let paired_only = args.iter().any(|a| a == "--paired-only");
    // The side-by-side figure's two points: issue 19's, or a hundredth of them in a smoke run.
    let pair = if bench {
        PAIRED
    } else {
        (PAIRED.0 / 100, PAIRED.1 / 100)
    };
    let runs = [
        ("sgim-pb", "configs/setups/simulation.toml", "SGIM-PB"),
        (
            "goal-babbling",
            "configs/setups/planar-arm.toml",
            "GoalBabbling",
        ),
    ];
    if child {
        // One learner's figure, in a process of its own: memory freed by another learner would
        // otherwise count as resident for this one.
        let (name, setup, algorithm) = runs
            .into_iter()
            .find(|r| only.as_deref() == Some(r.0))
            .expect("--child with --only sgim-pb|goal-babbling");
        if paired_only {
            paired(name, setup, algorithm, pair);
        } else {
            grow(name, setup, algorithm, max);
        }
        return;
    }
    let selected = || {
        runs.iter()
            .filter(|r| only.as_ref().is_none_or(|o| o == r.0))
    };
    let run_child = |name: &str, extra: &[&str]| {
        let ok = std::process::Command::new(std::env::current_exe().unwrap())
            .args(&args[1..])
            .args(["--only", name, "--child"])
            .args(extra)
            .status()
            .unwrap()
            .success();
        assert!(ok, "{name} failed");
    };
    if !paired_only {
        println!("| learner | iterations | us per iteration (median of slices) | us per iteration (CPU time) | records | resident bytes per record |");
        println!("|---|---|---|---|---|---|");
        for (name, ..) in selected() {
            run_child(name, &[]);
        }
        println!();
    }
    println!("| learner | iterations | us per iteration (CPU time, mean of the slices) | ratio of each pair | ratio |");
    println!("|---|---|---|---|---|");
    for (name, ..) in selected() {
        run_child(name, &["--paired-only"]);
    }
}
