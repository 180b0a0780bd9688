//! A learner's procedure dataset on the network: the publisher that streams its records to the
//! broker as it learns (CongestionControl::Block: a record is never dropped on a full queue), and
//! the batch fetch of another learner's dataset at start (SGIM-TL).

use crate::error::FleetError;
use crate::exchange;
use agents::learner::TransferRecord;
use common::wire::{
    self, keys, DatasetQuery, Message, ProcedureRecordMsg, ProcedureRecords, WireError,
};
use common::World;
use std::time::Duration;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

/// Records per published batch: about 200 bytes each, far below the 1 MiB frame limit.
pub const PUBLISH_BATCH: usize = 1000;

/// Streams a learner's procedure records, numbered 0, 1, 2...
pub struct DatasetPublisher {
    learner: String,
    setup: String,
    publisher: Publisher<'static>,
    sent: usize,
}

impl DatasetPublisher {
    pub fn new(session: &Session, learner: &str, setup: &str) -> Result<Self, FleetError> {
        let key = keys::dataset_records(learner)?;
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| FleetError::zenoh(format!("publisher {key}"), e))?;
        Ok(DatasetPublisher {
            learner: learner.to_string(),
            setup: setup.to_string(),
            publisher,
            sent: 0,
        })
    }

    /// Publishes the records of `all` (the learner's whole procedure memory) not sent yet.
    pub fn publish(&mut self, all: &[TransferRecord]) -> Result<usize, FleetError> {
        let start = self.sent;
        while self.sent < all.len() {
            let end = (self.sent + PUBLISH_BATCH).min(all.len());
            let records = all[self.sent..end]
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    ProcedureRecordMsg::new(
                        (self.sent + i) as u64,
                        &r.procedure,
                        r.len,
                        &r.outcomes,
                    )
                })
                .collect();
            let frame = wire::encode(&Message::ProcedureRecords(ProcedureRecords {
                learner: self.learner.clone(),
                setup: self.setup.clone(),
                records,
            }))?;
            self.publisher
                .put(frame)
                .wait()
                .map_err(|e| FleetError::zenoh("publishing procedure records", e))?;
            self.sent = end;
        }
        Ok(self.sent - start)
    }

    /// Records published so far.
    pub fn sent(&self) -> usize {
        self.sent
    }
}

/// Fetches the whole dataset of `learner` from the broker, in batches of at most `batch` records,
/// each awaited at most `timeout`, until an empty batch. Records must come numbered 0, 1, 2...
/// without gaps.
pub fn fetch(
    session: &Session,
    learner: &str,
    batch: u32,
    timeout: Duration,
) -> Result<Vec<ProcedureRecordMsg>, FleetError> {
    let key = keys::dataset_query(learner)?;
    let batch = batch.max(1);
    let mut out: Vec<ProcedureRecordMsg> = Vec::new();
    loop {
        let q = Message::DatasetQuery(DatasetQuery {
            request_id: out.len() as u64,
            learner: learner.to_string(),
            from_seq: out.len() as u64,
            max_records: batch,
        });
        match exchange::ask(session, &key, &q, timeout)? {
            Message::ProcedureRecords(r) => {
                let n = r.records.len();
                for rec in r.records {
                    if rec.seq != out.len() as u64 {
                        return Err(FleetError::Dataset(format!(
                            "dataset {learner}: record {} where {} was expected",
                            rec.seq,
                            out.len()
                        )));
                    }
                    out.push(rec);
                }
                // The broker may send fewer than asked (its reply limit): the end is an empty batch.
                if n == 0 {
                    return Ok(out);
                }
            }
            Message::Error(e) => {
                return Err(FleetError::Refused {
                    peer: key,
                    what: format!("{:?}", e.code),
                    message: e.message,
                })
            }
            other => {
                return Err(FleetError::Refused {
                    peer: key,
                    what: exchange::message_name(&other).into(),
                    message: "expected ProcedureRecords".into(),
                })
            }
        }
    }
}

/// Records for a learner in `world`: every space they name must be one of its spaces.
pub fn to_transfer(
    learner: &str,
    records: &[ProcedureRecordMsg],
    world: &World,
) -> Result<Vec<TransferRecord>, FleetError> {
    records
        .iter()
        .map(|r| {
            let lacking = r
                .spaces
                .iter()
                .chain(r.outcomes.iter().map(|(s, _)| s))
                .find(|s| !world.has_space(**s));
            if let Some(s) = lacking {
                return Err(FleetError::Wire(WireError::Invalid(format!(
                    "dataset {learner}: record {} is in {s}, which this setup does not have",
                    r.seq
                ))));
            }
            let (procedure, len, outcomes) = r.parts();
            Ok(TransferRecord {
                procedure,
                len,
                outcomes,
            })
        })
        .collect()
}
