//! What a broker is told (`sgim broker`'s flags).

use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct BrokerConfig {
    /// Folder of the dataset files.
    pub store: PathBuf,
    /// How long a forwarded request waits for its teacher.
    pub forward_timeout: Duration,
    /// How long the registry waits for a new teacher's announcement.
    pub info_timeout: Duration,
    /// How many times the registry asks a new teacher for its announcement before it gives up
    /// on it (a teacher may declare its token before its queryables); the waits between tries
    /// double from 100 ms (`FIRST_RETRY`).
    pub info_tries: u32,
    /// When a failing teacher leaves the round robin, and for how long.
    pub bench: crate::registry::Bench,
}

/// The wait before the second announcement query; each further one waits twice as long.
pub const FIRST_RETRY: Duration = Duration::from_millis(100);
