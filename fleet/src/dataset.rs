//! A learner's procedure dataset on the network: the publisher that streams its records to the
//! broker as it learns (CongestionControl::Block: a record is never dropped on a full queue), and
//! the batch fetch of another learner's dataset at start (SGIM-TL).
//!
//! The stream is reliable end to end: the broker acknowledges what it has synced to disk
//! (DatasetAck: every record before next_seq), and the publisher resends from the last
//! acknowledgement when the broker reports a gap (it restarted, or a link was cut) or when an
//! acknowledgement is overdue. The learner keeps every record in memory anyway, so nothing is
//! buffered twice; the broker skips duplicates, so a resend never doubles a record.
//!
//! Each batch names the run that made it (`run`): the broker refuses another run's records
//! under a dataset's name, and a refusal ends the publishing with
//! [`FleetError::DatasetRefused`] (broker/src/store.rs).

use crate::error::FleetError;
use crate::exchange;
use agents::ProcedureRecord;
use common::wire::{self, keys, DatasetQuery, Message, ProcedureRecordMsg, ProcedureRecords};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

/// Records per published batch: about 200 bytes each, far below the 1 MiB frame limit.
pub const PUBLISH_BATCH: usize = 1000;

/// Resend unacknowledged records after this long without an acknowledgement.
pub const RESEND_AFTER: Duration = Duration::from_millis(1000);

#[derive(Debug, Default)]
struct Acks {
    /// Every record before this is on the broker's disk.
    next: usize,
    /// The broker saw a gap: resend from `next`.
    gap: bool,
    /// The broker refused the records, saying why.
    refused: Option<String>,
}

/// Streams a learner's procedure records, numbered 0, 1, 2...
pub struct DatasetPublisher {
    learner: String,
    setup: String,
    run: String,
    publisher: Publisher<'static>,
    sent: usize,
    last_send: Instant,
    resends: usize,
    acks: Arc<Mutex<Acks>>,
    _ack_subscriber: Subscriber<()>,
}

impl DatasetPublisher {
    /// The publisher of `learner`'s records, made by the run `run` (its identity: see
    /// `common::wire::ProcedureRecords::run`).
    pub fn new(
        session: &Session,
        learner: &str,
        setup: &str,
        run: &str,
    ) -> Result<Self, FleetError> {
        let key = keys::dataset_records(learner)?;
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| FleetError::zenoh(format!("publisher {key}"), e))?;
        let acks = Arc::new(Mutex::new(Acks::default()));
        let (a, me) = (acks.clone(), learner.to_string());
        let key = keys::dataset_ack(learner)?;
        let ack_subscriber = session
            .declare_subscriber(key.clone())
            .callback(
                move |sample| match wire::decode(&sample.payload().to_bytes()) {
                    Ok(Message::DatasetAck(ack)) if ack.learner == me => {
                        let mut a = a.lock().unwrap_or_else(|p| p.into_inner());
                        if !ack.refused.is_empty() {
                            a.refused = Some(ack.refused);
                            return;
                        }
                        // Acknowledgements may come out of order: keep the furthest, but a gap
                        // report (a restarted broker) is believed as it is.
                        if ack.gap {
                            a.next = ack.next_seq as usize;
                            a.gap = true;
                        } else {
                            a.next = a.next.max(ack.next_seq as usize);
                        }
                    }
                    Ok(_) => {
                        tracing::warn!("{me}: a frame on its ack key that is not its DatasetAck")
                    }
                    Err(e) => tracing::warn!("{me}: refused an acknowledgement: {e}"),
                },
            )
            .wait()
            .map_err(|e| FleetError::zenoh(format!("subscriber {key}"), e))?;
        Ok(DatasetPublisher {
            learner: learner.to_string(),
            setup: setup.to_string(),
            run: run.to_string(),
            publisher,
            sent: 0,
            last_send: Instant::now(),
            resends: 0,
            acks,
            _ack_subscriber: ack_subscriber,
        })
    }

    /// Records the broker has acknowledged (on its disk).
    pub fn acked(&self) -> usize {
        self.acks.lock().unwrap_or_else(|p| p.into_inner()).next
    }

    /// How many times the stream went back to the last acknowledgement.
    pub fn resends(&self) -> usize {
        self.resends
    }

    /// The broker's refusal, if it refused the records.
    fn check_refused(&self) -> Result<(), FleetError> {
        let a = self.acks.lock().unwrap_or_else(|p| p.into_inner());
        match &a.refused {
            Some(reason) => Err(FleetError::DatasetRefused {
                learner: self.learner.clone(),
                reason: reason.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Goes back to the last acknowledgement if the broker reported a gap, or if records sent
    /// have waited for their acknowledgement longer than [`RESEND_AFTER`].
    fn rewind(&mut self) {
        let mut a = self.acks.lock().unwrap_or_else(|p| p.into_inner());
        let overdue = a.next < self.sent && self.last_send.elapsed() > RESEND_AFTER;
        if (a.gap || overdue) && a.next < self.sent {
            tracing::info!(
                "{}: resending from record {} (sent up to {})",
                self.learner,
                a.next,
                self.sent
            );
            self.sent = a.next;
            self.resends += 1;
        }
        a.gap = false;
    }

    /// Publishes the records of `all` (the learner's whole procedure memory) not sent yet, and
    /// again those not acknowledged in time.
    pub fn publish(&mut self, all: &[ProcedureRecord]) -> Result<usize, FleetError> {
        self.check_refused()?;
        self.rewind();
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
                run: self.run.clone(),
                records,
            }))?;
            self.publisher
                .put(frame)
                .wait()
                .map_err(|e| FleetError::zenoh("publishing procedure records", e))?;
            self.sent = end;
            self.last_send = Instant::now();
        }
        Ok(self.sent.saturating_sub(start))
    }

    /// Publishes what is left and waits at most `limit` until the broker has acknowledged every
    /// record, resending as needed. Returns the records acknowledged.
    pub fn finish(
        &mut self,
        all: &[ProcedureRecord],
        limit: Duration,
    ) -> Result<usize, FleetError> {
        let end = Instant::now() + limit;
        loop {
            self.publish(all)?;
            let acked = self.acked();
            self.check_refused()?;
            if acked >= all.len() || Instant::now() > end {
                return Ok(acked);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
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
