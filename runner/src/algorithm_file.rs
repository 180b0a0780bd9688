//! `--algorithm NAME` or an algorithm file: a shipped algorithm by name
//! ([`agents::AlgorithmConfig::shipped`]), or a TOML file of the same form read here (the
//! learner's crate does no I/O).

use agents::AlgorithmConfig;
use common::{config, ConfigError};
use std::path::Path;

/// A shipped algorithm by name (case-insensitive), or an algorithm file's path (`.toml`).
pub fn resolve(name_or_path: &str) -> Result<AlgorithmConfig, ConfigError> {
    resolve_at(Path::new(name_or_path), name_or_path)
}

/// The same, named in `config_file` (an experiment file): a relative algorithm file's path is
/// relative to that file, as its setup's is.
pub fn resolve_in(config_file: &Path, name_or_path: &str) -> Result<AlgorithmConfig, ConfigError> {
    resolve_at(
        &config::relative_to(config_file, Path::new(name_or_path)),
        name_or_path,
    )
}

fn resolve_at(path: &Path, name_or_path: &str) -> Result<AlgorithmConfig, ConfigError> {
    if path.extension().is_some_and(|e| e == "toml") {
        let a: AlgorithmConfig = config::load_toml(path)?;
        a.validate(path)?;
        return Ok(a);
    }
    AlgorithmConfig::shipped(name_or_path)
}
