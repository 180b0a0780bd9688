//! What the CLI tests share: running `sgim`, checking refusals, scratch folders.
#![allow(dead_code)] // each test binary uses its own part

pub mod egm;
pub mod fleet;
pub mod netns;
pub mod procs;
pub mod proxy;
pub mod relay;
pub mod viewer;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The files of a run's results that its seed fixes byte for byte: what `sgim run`, `sgim
/// agent` and every run of `sgim experiment` write.
pub const RESULT_FILES: [&str; 6] = [
    "evaluation.csv",
    "execution.csv",
    "choices.csv",
    "hierarchy.csv",
    "routes.csv",
    "action_sizes.csv",
];

/// Asserts that the runs in folders `a` and `b` have the same results, byte for byte; `what`
/// names the comparison in the failure.
pub fn same_results(a: &Path, b: &Path, what: &str) {
    let read = |dir: &Path, f: &str| {
        let p = dir.join(f);
        std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    for f in RESULT_FILES {
        assert!(read(a, f) == read(b, f), "{what}: {f} differs");
    }
}

/// Held by a test whose processes must keep real time (a controller at 250 Hz and a driver
/// that refuses to drift from it): the tests of one binary otherwise run side by side and, on a
/// two-core machine in the debug profile, starve each other's sockets past the safety limits.
pub fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding it leaves nothing behind that the next one needs.
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `sgim` from the repository's root.
pub fn sgim(args: &[&str]) -> Output {
    sgim_with_env(args, &[])
}

/// [`sgim`] with these environment variables set.
pub fn sgim_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sgim"))
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root())
        .output()
        .expect("sgim runs")
}

/// Asserts success, showing stderr otherwise.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs a command that must fail cleanly: non-zero exit, no panic, and every needle in stderr.
pub fn refused(args: &[&str], needles: &[&str]) {
    let out = sgim(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(
            err.contains(n),
            "{args:?}: stderr should mention {n:?}: {err}"
        );
    }
}

/// A scratch folder removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("sgim-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    pub fn path(&self, p: &str) -> String {
        self.0.join(p).to_string_lossy().into_owned()
    }

    /// Writes `text` into file `name` of the folder and returns its path.
    pub fn write(&self, name: &str, text: &str) -> String {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Copies a file or a folder tree (parents made as needed).
pub fn copy_tree(from: &std::path::Path, to: &std::path::Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &to.join(e.file_name()));
        }
    } else {
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(from, to).unwrap();
    }
}
