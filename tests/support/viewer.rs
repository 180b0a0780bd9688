//! What the tests with a Foxglove-compatible client share (tests/viewer.rs, tests/live.rs): the
//! channels of a record, and node with tests/viewer's packages, or a clear SKIPPED (a failure
//! under SGIM_REQUIRE_VIEWER, as in CI).

use super::root;
use std::path::PathBuf;
use std::process::Command;

/// Every channel of a YuMi run's record.
pub const TOPICS: [&str; 8] = [
    "/episodes",
    "/evaluation",
    "/interest_map",
    "/teachers/requests",
    "/teachers/answers",
    "/scene/arm",
    "/scene/table",
    "/tf",
];

fn skip_or_fail(why: &str) -> Option<PathBuf> {
    if std::env::var_os("SGIM_REQUIRE_VIEWER").is_some() {
        panic!("SGIM_REQUIRE_VIEWER is set but {why}");
    }
    eprintln!(
        "SKIPPED: {why}; install node and run `npm ci` in tests/viewer (tests/viewer/README.md) \
         to run this test"
    );
    None
}

/// The node binary (SGIM_NODE, else `node`), when it runs and tests/viewer/node_modules has
/// every one of `packages`.
pub fn node(packages: &[&str]) -> Option<PathBuf> {
    let node = std::env::var_os("SGIM_NODE")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("node"));
    let runs = Command::new(&node)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !runs {
        return skip_or_fail(&format!("{} does not run", node.display()));
    }
    let modules = root().join("tests/viewer/node_modules");
    for package in packages {
        if !modules.join(package).join("package.json").is_file() {
            return skip_or_fail(&format!("tests/viewer/node_modules has no {package}"));
        }
    }
    Some(node)
}
