//! What the learner's side hands to the writer thread at once.

use super::messages::{self, InterestMapMsg};
use agents::evaluation::MeanErrors;
use common::{Action, Space};
use serde::Serialize;

/// Episodes handed to the writer thread at once: waking a thread costs tens of microseconds on a
/// busy machine, a batch pays it once (docs/records.md).
pub(super) const BATCH_EPISODES: usize = 64;

/// An episode to replay in 3D, from `t0`.
pub(super) struct TraceJob {
    pub t0: u64,
    pub action: Action,
    pub goal: Option<(Space, Vec<f64>)>,
    pub label: String,
}

/// An evaluation and its interest-map snapshot, left for the writer to encode: evaluations keep
/// every number in full, not the learner's side's five decimals.
pub(super) struct EvaluationJob {
    pub t: u64,
    pub iteration: usize,
    pub coverage: MeanErrors,
    pub execution: MeanErrors,
    pub map: InterestMapMsg,
}

/// One thing for the writer to write into the file; a batch holds them in log-time order.
pub(super) enum PendingWrite {
    /// A message already encoded in the batch's `data[start..end]`.
    Encoded {
        topic: &'static str,
        t: u64,
        start: usize,
        end: usize,
    },
    Trace(TraceJob),
    Evaluation(EvaluationJob),
}

/// Messages encoded by the learner's side, and the work left for the writer: one buffer for all
/// the messages, so that a batch is a few allocations, reused batch after batch.
pub(super) struct EncodedBatch {
    pub data: Vec<u8>,
    pub writes: Vec<PendingWrite>,
    pub episodes: usize,
}

impl Default for EncodedBatch {
    fn default() -> Self {
        // Room for a batch of long procedural episodes without growing.
        EncodedBatch {
            data: Vec::with_capacity(BATCH_EPISODES * 4096),
            writes: Vec::with_capacity(2 * BATCH_EPISODES),
            episodes: 0,
        }
    }
}

impl EncodedBatch {
    /// Encodes a message into the batch.
    pub(super) fn push<T: Serialize>(&mut self, topic: &'static str, t: u64, msg: &T) {
        let start = self.data.len();
        // Writing JSON into a Vec fails only for maps with non-string keys, which no message
        // has: such a message would be dropped, never half-written.
        if messages::to_writer(&mut self.data, msg).is_ok() {
            self.writes.push(PendingWrite::Encoded {
                topic,
                t,
                start,
                end: self.data.len(),
            });
        } else {
            self.data.truncate(start);
        }
    }

    /// Empties the batch and keeps its buffers, for the learner's side to fill again.
    pub(super) fn clear(&mut self) {
        self.data.clear();
        self.writes.clear();
        self.episodes = 0;
    }
}
