//! Live transfer: the broker answers as a procedural teacher (`LiveTransfer`) drawn from the
//! other learners' datasets as they grow. Asked for a goal in a space, it demonstrates the
//! procedure of another learner whose outcome in that space is nearest to the goal, the way a
//! procedural teacher demonstrates from its repertoire; the requester's own records are left out.

use crate::store::Store;
use common::wire::{DemoBody, DemoReply, DemoRequest, ErrorCode, LIVE_TRANSFER_TEACHER};

/// The demonstration for `r`, or why there is none.
pub fn demonstrate(store: &Store, r: &DemoRequest) -> Result<DemoReply, (ErrorCode, String)> {
    let none = || {
        (
            ErrorCode::NoTeacher,
            format!("no other learner's record reaches {} yet", r.space),
        )
    };
    let (coords, owners) = store.points.get(&r.space).ok_or_else(none)?;
    let d = r.space.dims();
    let mut best: Option<(f64, usize)> = None;
    for (i, p) in coords.chunks_exact(d).enumerate() {
        if store.learner(owners[i].0) == r.learner {
            continue;
        }
        let dist: f64 = p.iter().zip(&r.goal).map(|(a, b)| (a - b) * (a - b)).sum();
        if best.is_none_or(|(b, _)| dist < b) {
            best = Some((dist, i));
        }
    }
    let (_, i) = best.ok_or_else(none)?;
    let (learner, rec) = owners[i];
    let record = &store.datasets[store.learner(learner)].records[rec as usize];
    Ok(DemoReply {
        request_id: r.request_id,
        teacher: LIVE_TRANSFER_TEACHER.to_string(),
        space: r.space,
        outcome: coords[i * d..(i + 1) * d].to_vec(),
        demo: DemoBody::Procedure {
            spaces: record.spaces,
            subgoals: record.subgoals.clone(),
        },
    })
}
