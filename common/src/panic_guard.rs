//! Untrusted files read by a parser that may panic on them (the mcap crate does on some corrupt
//! files): the panic becomes an error that names the file, and the process goes on.

use std::path::Path;

/// Runs `parse` on the contents of `path`, turning a panic into an error message.
pub fn parse_guarded<T>(path: &Path, parse: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(parse)).map_err(|p| {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        format!(
            "corrupt file: the MCAP reader failed on {} ({why})",
            path.display()
        )
    })
}
