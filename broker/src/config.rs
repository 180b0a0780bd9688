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
}
