//! The learner's memory (paper, section 3.3: Memo): every step of every action it executed, with
//! the outcomes reached so far, and every procedure it carried out, with what it reached.
//!
//! Indexed per outcome space for actions and per outcome space for procedures (procedures of
//! every pair of spaces compete on perf), each index searched exactly for the least perf
//! ([`PerfIndex`]), all incremental. Procedures are indexed once more per (outcome space, pair
//! of spaces): the neighbours of a procedure's local regression share its pair, so that their
//! subgoals are coordinates of the same spaces. A transferred
//! procedure dataset (SGIM-TL) has indexes of its own: it serves local exploration of procedures
//! only, never the inverse model's exploitation, interest or evaluation.
//!
//! No duplicate records: an action step whose outcome in a space is exactly one already indexed
//! there, by a step no longer, is not indexed again (its record stays, for the action's longer
//! steps). Such a copy could never be M's choice (the stored one is as near and no longer), and
//! copies would crowd the neighbours a local regression uses: the noise-free replay of a
//! sub-action, part of every procedure carried out, reaches its outcomes again exactly.

use crate::error::StateError;
use crate::index::OutcomeIndex;
use crate::perf_index::{Best, PerfIndex};
use common::outcome::{Bounds, MAX_DIMS, N_SPACES};
use common::teacher::Procedure;
use common::{Action, Outcome, Outcomes, Space};
use foldhash::HashMap;
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::cell::Cell;
use std::collections::hash_map::Entry;
use std::collections::BTreeMap;

/// One step of an executed action: the prefix of `len` primitives of episode `episode`. Its
/// outcomes live in the indexes (see [`Memory::add_episode`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub episode: u32,
    pub len: u32,
}

/// A procedure carried out, the length of the action it became, and what that action reached.
/// Also the record of a transferred dataset (SGIM-TL).
#[derive(Debug, Clone, PartialEq)]
pub struct ProcedureRecord {
    pub procedure: Procedure,
    pub len: usize,
    pub outcomes: Outcomes,
}

/// A procedure record as a checkpoint keeps it: its outcomes as (space, coordinates) pairs.
#[derive(Serialize)]
struct ProcedureRecordRef<'a> {
    procedure: &'a Procedure,
    len: usize,
    outcomes: Vec<(Space, &'a [f64])>,
}

#[derive(Deserialize)]
struct ProcedureRecordRepr {
    procedure: Procedure,
    len: usize,
    outcomes: Vec<(Space, Vec<f64>)>,
}

impl Serialize for ProcedureRecord {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        ProcedureRecordRef {
            procedure: &self.procedure,
            len: self.len,
            outcomes: self
                .outcomes
                .iter()
                .map(|(sp, o)| (sp, o.as_slice()))
                .collect(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for ProcedureRecord {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let r = ProcedureRecordRepr::deserialize(d)?;
        for (s, g) in r.procedure.spaces.iter().zip(&r.procedure.subgoals) {
            if g.len() != s.dims() || g.iter().any(|v| !v.is_finite()) {
                return Err(D::Error::custom(format!(
                    "a procedure's subgoal in {s} has {} coordinates, {} finite ones expected",
                    g.len(),
                    s.dims()
                )));
            }
        }
        let mut outcomes = Outcomes::default();
        for (s, v) in &r.outcomes {
            if v.len() != s.dims() || v.iter().any(|x| !x.is_finite()) {
                return Err(D::Error::custom(format!(
                    "a procedure's outcome in {s} has {} coordinates, {} finite ones expected",
                    v.len(),
                    s.dims()
                )));
            }
            outcomes.set(*s, Some(Outcome::new(v)));
        }
        Ok(ProcedureRecord {
            procedure: r.procedure,
            len: r.len,
            outcomes,
        })
    }
}

/// Every episode's action, their parameters end to end in chunks of [`ActionStore::CHUNK`]
/// values: storing an episode allocates nothing of its own (a vector per action did, with its
/// header and the allocator's rounding), and a record's parameters are one indirection nearer.
/// Chunks, not one vector, so that the store never moves what it holds: one vector's doubling
/// copied it all and held both copies at once (7 to 12 MB more resident memory at the peak of a
/// 25,000-iteration SGIM-PB run).
#[derive(Debug, Default)]
struct ActionStore {
    chunks: Vec<Vec<f64>>,
    /// Each episode's chunk, first parameter in it, number of parameters and primitive size.
    episodes: Vec<[u32; 4]>,
}

impl ActionStore {
    /// Parameters in a chunk (512 KB); an action longer than that has a chunk of its own.
    const CHUNK: usize = 1 << 16;

    fn push(&mut self, action: &Action) {
        let params = action.params();
        let room = self
            .chunks
            .last()
            .is_some_and(|c| c.len() + params.len() <= c.capacity());
        if !room {
            let mut chunk = Vec::new();
            chunk.reserve_exact(params.len().max(Self::CHUNK));
            self.chunks.push(chunk);
        }
        let chunk = self.chunks.len() - 1;
        let last = &mut self.chunks[chunk];
        let as_u32 = |n: usize| u32::try_from(n).expect("a chunk holds fewer than 2^32 values");
        self.episodes.push([
            as_u32(chunk),
            as_u32(last.len()),
            as_u32(params.len()),
            as_u32(action.dim()),
        ]);
        last.extend_from_slice(params);
    }

    fn len(&self) -> usize {
        self.episodes.len()
    }

    /// How many primitives episode `i` has, if there is such an episode.
    fn primitives(&self, i: usize) -> Option<usize> {
        let [_, _, n, dim] = *self.episodes.get(i)?;
        Some((n / dim.max(1)) as usize)
    }

    /// Episode `i`'s primitive size and parameters.
    fn get(&self, i: usize) -> (usize, &[f64]) {
        let [chunk, start, n, dim] = self.episodes[i].map(|v| v as usize);
        (dim, &self.chunks[chunk][start..start + n])
    }

    /// Episode `i`'s primitive size and the parameters of its first `n` primitives (all of
    /// them if it has fewer).
    fn prefix_of(&self, i: usize, n: usize) -> (usize, &[f64]) {
        let (dim, params) = self.get(i);
        (dim, &params[..(n * dim).min(params.len())])
    }

    /// The parameters of episode `i`'s first `n` primitives.
    fn prefix_params(&self, i: usize, n: usize) -> &[f64] {
        self.prefix_of(i, n).1
    }

    /// Episode `i`'s first `n` primitives as an action.
    fn prefix(&self, i: usize, n: usize) -> Action {
        let (dim, params) = self.prefix_of(i, n);
        Action::new(dim, params.to_vec()).expect("an action was checked when it was stored")
    }
}

/// The store as a checkpoint writes it: a sequence of actions, each as [`Action`] serialises
/// (its primitive size, then its parameters), the form checkpoints have always had.
struct ActionsRef<'a>(&'a ActionStore);

impl Serialize for ActionsRef<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct ActionRef<'b> {
            dim: usize,
            params: &'b [f64],
        }
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for i in 0..self.0.len() {
            let (dim, params) = self.0.get(i);
            seq.serialize_element(&ActionRef { dim, params })?;
        }
        seq.end()
    }
}

/// What a checkpoint keeps of a memory: everything but the bounds and gamma (the run's
/// parameters) and the transferred dataset (given again at resume). The indexes are stored as
/// their points and rebuilt by inserting them again with the records' lengths
/// ([`PerfIndex::rebuild`]).
#[derive(Serialize)]
pub struct MemoryRef<'a> {
    actions: ActionsRef<'a>,
    records: &'a [Record],
    action_index: Vec<&'a OutcomeIndex>,
    procedures: &'a [ProcedureRecord],
    procedure_index: Vec<&'a OutcomeIndex>,
}

/// An action as stored (checked again when restored).
#[derive(Deserialize)]
struct ActionRepr {
    dim: usize,
    params: Vec<f64>,
}

/// A memory read from a checkpoint, checked by [`Memory::restore`].
#[derive(Deserialize)]
pub struct MemoryState {
    actions: Vec<ActionRepr>,
    records: Vec<Record>,
    action_index: Vec<OutcomeIndex>,
    procedures: Vec<ProcedureRecord>,
    procedure_index: Vec<OutcomeIndex>,
}

/// A stored record found for a goal: its id, distance, length n, performance d * gamma^n and
/// outcome (normalised).
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    pub id: u32,
    pub distance: f64,
    pub len: usize,
    pub perf: f64,
    pub outcome: [f64; MAX_DIMS],
}

impl From<Best> for Candidate {
    fn from(b: Best) -> Self {
        Candidate {
            id: b.neighbour.item,
            distance: b.neighbour.dist2.sqrt(),
            len: b.len,
            perf: b.perf,
            outcome: b.neighbour.point,
        }
    }
}

/// The exact key of a normalised outcome of a space (-0 and +0 alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct OutcomeKey {
    space: usize,
    bits: [u64; MAX_DIMS],
}

/// Hashed as two 128-bit words and the space: a hasher takes each in one multiplication, where
/// an array of words is hashed as a slice of bytes (foldhash's long-input path, several times
/// the work; the key is hashed two or three times an episode).
impl std::hash::Hash for OutcomeKey {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        const _: () = assert!(MAX_DIMS == 4, "OutcomeKey hashes four coordinates");
        let [a, b, c, d] = self.bits.map(u128::from);
        h.write_u128(a | b << 64);
        h.write_u128(c | d << 64);
        h.write_usize(self.space);
    }
}

fn outcome_key(s: Space, normalised: &[f64]) -> OutcomeKey {
    let mut bits = [0u64; MAX_DIMS];
    for (b, v) in bits.iter_mut().zip(&normalised[..s.dims()]) {
        *b = (v + 0.0).to_bits();
    }
    OutcomeKey {
        space: s.index(),
        bits,
    }
}

/// The key of a per-pair procedure index: (outcome space, first subgoal's space, second's).
type PairKey = (usize, usize, usize);

/// Procedures indexed per (outcome space, pair of spaces), by normalised outcome.
type PairIndexes = BTreeMap<PairKey, OutcomeIndex>;

fn pair_key(s: Space, spaces: &[Space; 2]) -> PairKey {
    (s.index(), spaces[0].index(), spaces[1].index())
}

/// How often the outcomes asked about in a space were stored ones exactly, so that
/// [`Memory::nearest_distance`] looks them up in `shortest` only where that finds some. It spares
/// a search for a third of the outcomes SGIM-PB asks about after an episode (objects left where
/// they were); goal babbling's tip never comes back exactly, and its look-ups, a cache miss in a
/// table as large as the memory, were 2 % of its iteration. The answer is the same either way.
#[derive(Debug, Clone, Copy, Default)]
struct Shortcut {
    asked: u64,
    tried: u64,
    found: u64,
}

impl Shortcut {
    /// Tried for a space's first 64 outcomes, then while one in 16 was found, and for every
    /// 64th outcome otherwise (so that it comes back when outcomes start to repeat).
    fn worth_trying(&self) -> bool {
        self.tried < 64 || self.found * 16 >= self.tried || self.asked.is_multiple_of(64)
    }
}

#[derive(Debug)]
pub struct Memory {
    bounds: [Bounds; N_SPACES],
    gamma: f64,
    actions: ActionStore,
    records: Vec<Record>,
    action_index: Vec<PerfIndex>,
    /// The shortest length at which each indexed action outcome was reached (foldhash: only
    /// looked up, never walked, so its order cannot reach a result).
    shortest: HashMap<OutcomeKey, u32>,
    /// Per space, how [`Memory::nearest_distance`]'s look-up in `shortest` has done.
    shortcuts: [Cell<Shortcut>; N_SPACES],
    procedures: Vec<ProcedureRecord>,
    procedure_index: Vec<PerfIndex>,
    procedure_pairs: PairIndexes,
    transferred: Vec<ProcedureRecord>,
    transferred_index: Vec<PerfIndex>,
    transferred_pairs: PairIndexes,
}

fn indexes() -> Vec<PerfIndex> {
    Space::ALL
        .iter()
        .map(|s| PerfIndex::new(s.dims()))
        .collect()
}

impl Memory {
    /// An empty memory; `bounds` normalises each space, `gamma` weighs action length in perf.
    pub fn new(bounds: [Bounds; N_SPACES], gamma: f64) -> Self {
        Memory {
            bounds,
            gamma,
            actions: ActionStore::default(),
            records: Vec::new(),
            action_index: indexes(),
            shortest: HashMap::default(),
            shortcuts: Default::default(),
            procedures: Vec::new(),
            procedure_index: indexes(),
            procedure_pairs: PairIndexes::new(),
            transferred: Vec::new(),
            transferred_index: indexes(),
            transferred_pairs: PairIndexes::new(),
        }
    }

    /// What a checkpoint keeps of this memory.
    pub fn state(&self) -> MemoryRef<'_> {
        MemoryRef {
            actions: ActionsRef(&self.actions),
            records: &self.records,
            action_index: self.action_index.iter().map(PerfIndex::all).collect(),
            procedures: &self.procedures,
            procedure_index: self.procedure_index.iter().map(PerfIndex::all).collect(),
        }
    }

    /// Replaces this memory's own records (not the transferred ones) with a checkpoint's, after
    /// checking that they fit together and this robot (`primitive_dim` parameters per
    /// primitive): an error says what does not.
    pub fn restore(&mut self, state: MemoryState, primitive_dim: usize) -> Result<(), StateError> {
        let mut actions = ActionStore::default();
        for (i, a) in state.actions.into_iter().enumerate() {
            if a.dim != primitive_dim {
                return Err(StateError::PrimitiveSize {
                    episode: i,
                    found: a.dim,
                    expected: primitive_dim,
                });
            }
            let action = Action::new(a.dim, a.params)
                .map_err(|source| StateError::Action { episode: i, source })?;
            actions.push(&action);
        }
        for (i, r) in state.records.iter().enumerate() {
            let ok = (actions.primitives(r.episode as usize))
                .is_some_and(|n| r.len >= 1 && r.len as usize <= n);
            if !ok {
                return Err(StateError::MissingStep {
                    record: i,
                    step: r.len,
                    episode: r.episode,
                });
            }
        }
        for (what, index, n) in [
            ("action", &state.action_index, state.records.len()),
            ("procedure", &state.procedure_index, state.procedures.len()),
        ] {
            if index.len() != N_SPACES {
                return Err(StateError::IndexCount {
                    what,
                    found: index.len(),
                    expected: N_SPACES,
                });
            }
            for (s, idx) in Space::ALL.iter().zip(index) {
                if idx.dims() != s.dims() {
                    return Err(StateError::IndexDims {
                        what,
                        space: *s,
                        found: idx.dims(),
                        expected: s.dims(),
                    });
                }
                if idx.max_item().is_some_and(|m| m as usize >= n) {
                    return Err(StateError::IndexBeyond {
                        what,
                        space: *s,
                        stored: n,
                    });
                }
            }
        }
        let records = state.records;
        let procedures = state.procedures;
        self.action_index = state
            .action_index
            .into_iter()
            .map(|idx| PerfIndex::rebuild(idx, |id| records[id as usize].len as usize))
            .collect();
        self.procedure_index = state
            .procedure_index
            .into_iter()
            .map(|idx| PerfIndex::rebuild(idx, |id| procedures[id as usize].len))
            .collect();
        self.procedure_pairs.clear();
        for (id, r) in procedures.iter().enumerate() {
            Self::index_pairs(&self.bounds, &mut self.procedure_pairs, r, id as u32);
        }
        self.shortest.clear();
        for (s, idx) in Space::ALL.iter().zip(&self.action_index) {
            for (point, id) in idx.all().entries() {
                let len = records[id as usize].len;
                let shortest = self.shortest.entry(outcome_key(*s, point)).or_insert(len);
                *shortest = (*shortest).min(len);
            }
        }
        self.actions = actions;
        self.records = records;
        self.procedures = procedures;
        Ok(())
    }

    /// gamma of perf = d * gamma^n.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    pub fn bounds(&self, s: Space) -> &Bounds {
        &self.bounds[s.index()]
    }

    pub fn normalise(&self, s: Space, x: &[f64]) -> [f64; MAX_DIMS] {
        self.bounds[s.index()].normalise(x)
    }

    /// Stores an executed action and the outcomes of its completed steps (one record each).
    /// A step's outcome in a space is indexed only when no step as short or shorter reached
    /// exactly that point before (of this action, the step before; of any other), as this
    /// module's documentation says why.
    pub fn add_episode<'o>(
        &mut self,
        action: &Action,
        steps: impl IntoIterator<Item = &'o Outcomes>,
    ) {
        let episode = self.actions.len() as u32;
        self.actions.push(action);
        for (i, o) in steps.into_iter().enumerate() {
            let id = self.records.len() as u32;
            let len = (i + 1) as u32;
            for (s, out) in o.iter() {
                let n = self.normalise(s, out.as_slice());
                match self.shortest.entry(outcome_key(s, &n)) {
                    Entry::Occupied(e) if *e.get() <= len => continue,
                    Entry::Occupied(mut e) => *e.get_mut() = len,
                    Entry::Vacant(e) => {
                        e.insert(len);
                    }
                }
                self.action_index[s.index()].insert(&n, id, len as usize);
            }
            self.records.push(Record { episode, len });
        }
    }

    /// Stores a procedure carried out as an action of `len` primitives reaching `outcomes`.
    pub fn add_procedure(&mut self, procedure: Procedure, len: usize, outcomes: Outcomes) {
        let r = ProcedureRecord {
            procedure,
            len,
            outcomes,
        };
        Self::push_procedure(
            &self.bounds,
            &mut self.procedures,
            &mut self.procedure_index,
            &mut self.procedure_pairs,
            r,
        );
    }

    /// Stores a transferred procedure (SGIM-TL): for local exploration only.
    pub fn add_transferred(&mut self, record: ProcedureRecord) {
        Self::push_procedure(
            &self.bounds,
            &mut self.transferred,
            &mut self.transferred_index,
            &mut self.transferred_pairs,
            record,
        );
    }

    fn push_procedure(
        bounds: &[Bounds; N_SPACES],
        list: &mut Vec<ProcedureRecord>,
        index: &mut [PerfIndex],
        pairs: &mut PairIndexes,
        record: ProcedureRecord,
    ) {
        let id = list.len() as u32;
        for (s, out) in record.outcomes.iter() {
            let n = bounds[s.index()].normalise(out.as_slice());
            index[s.index()].insert(&n, id, record.len);
        }
        Self::index_pairs(bounds, pairs, &record, id);
        list.push(record);
    }

    /// Indexes procedure `id` under its pair, in every space it reached.
    fn index_pairs(
        bounds: &[Bounds; N_SPACES],
        pairs: &mut PairIndexes,
        record: &ProcedureRecord,
        id: u32,
    ) {
        for (s, out) in record.outcomes.iter() {
            let n = bounds[s.index()].normalise(out.as_slice());
            pairs
                .entry(pair_key(s, &record.procedure.spaces))
                .or_insert_with(|| OutcomeIndex::new(s.dims()))
                .insert(&n, id);
        }
    }

    pub fn records(&self) -> &[Record] {
        &self.records
    }

    pub fn record(&self, id: u32) -> &Record {
        &self.records[id as usize]
    }

    pub fn procedures(&self) -> &[ProcedureRecord] {
        &self.procedures
    }

    pub fn procedure(&self, id: u32) -> &ProcedureRecord {
        &self.procedures[id as usize]
    }

    pub fn transferred(&self) -> &[ProcedureRecord] {
        &self.transferred
    }

    pub fn transferred_procedure(&self, id: u32) -> &ProcedureRecord {
        &self.transferred[id as usize]
    }

    pub fn episodes(&self) -> usize {
        self.actions.len()
    }

    /// The action of a record: its episode's first `len` primitives.
    pub fn action_of(&self, r: &Record) -> Action {
        self.actions.prefix(r.episode as usize, r.len as usize)
    }

    /// The parameters of [`Memory::action_of`], borrowed.
    pub fn action_params_of(&self, r: &Record) -> &[f64] {
        self.actions
            .prefix_params(r.episode as usize, r.len as usize)
    }

    /// Number of distinct action outcomes indexed in space `s`.
    pub fn reached(&self, s: Space) -> usize {
        self.action_index[s.index()].len()
    }

    /// Normalised distance from `goal` (raw coordinates) to the nearest outcome reached in its
    /// space, if any.
    ///
    /// An outcome reached again exactly (a third of the outcomes a learner asks about after an
    /// episode: objects left where they were) is a key of `shortest`, which holds every indexed
    /// outcome: its distance is 0, found without a search of the tree.
    pub fn nearest_distance(&self, s: Space, goal: &[f64]) -> Option<f64> {
        let n = self.normalise(s, goal);
        let shortcut = &self.shortcuts[s.index()];
        let mut tally = shortcut.get();
        tally.asked += 1;
        let known = tally.worth_trying() && {
            let known = self.shortest.contains_key(&outcome_key(s, &n));
            tally.tried += 1;
            tally.found += u64::from(known);
            known
        };
        shortcut.set(tally);
        if known {
            return Some(0.0);
        }
        self.action_index[s.index()].nearest_distance(&n)
    }

    /// Normalised distance to the nearest procedure outcome (own and transferred).
    pub fn nearest_procedure_distance(
        &self,
        s: Space,
        goal: &[f64],
        with_transferred: bool,
    ) -> Option<f64> {
        let n = self.normalise(s, goal);
        let own = self.procedure_index[s.index()].nearest_distance(&n);
        let tr = if with_transferred {
            self.transferred_index[s.index()].nearest_distance(&n)
        } else {
            None
        };
        match (own, tr) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The action record of least perf for `goal` in space `s`, over the whole memory (M).
    pub fn best_action(&self, s: Space, goal: &[f64]) -> Option<Candidate> {
        let n = self.normalise(s, goal);
        self.action_index[s.index()]
            .best(&n, self.gamma)
            .map(Candidate::from)
    }

    /// The own procedure record of least perf for `goal` in space `s`.
    pub fn best_procedure(&self, s: Space, goal: &[f64]) -> Option<Candidate> {
        let n = self.normalise(s, goal);
        self.procedure_index[s.index()]
            .best(&n, self.gamma)
            .map(Candidate::from)
    }

    /// The transferred procedure record of least perf (SGIM-TL).
    pub fn best_transferred(&self, s: Space, goal: &[f64]) -> Option<Candidate> {
        let n = self.normalise(s, goal);
        self.transferred_index[s.index()]
            .best(&n, self.gamma)
            .map(Candidate::from)
    }

    /// The length of every action record reaching space `s`, while they all have one.
    pub fn one_action_length(&self, s: Space) -> Option<usize> {
        self.action_index[s.index()].one_length()
    }

    /// The `k` nearest action records of length `len` to `goal` in space `s`, nearest first
    /// (the neighbours of a local regression).
    pub fn nearest_actions_of_length(
        &self,
        s: Space,
        goal: &[f64],
        len: usize,
        k: usize,
    ) -> Vec<Candidate> {
        let index = &self.action_index[s.index()];
        let weight = index.weight(self.gamma, len);
        index.nearest_of_length_as(&self.normalise(s, goal), len, k, |n| {
            let d = n.dist2.sqrt();
            Candidate {
                id: n.item,
                distance: d,
                len,
                perf: d * weight,
                outcome: n.point,
            }
        })
    }

    /// The `k` nearest procedures (own, or transferred ones) to `goal` in space `s` whose pair of
    /// spaces is `spaces`, nearest first (the neighbours of a procedure's local regression).
    pub fn nearest_procedures_of_pair(
        &self,
        s: Space,
        goal: &[f64],
        spaces: &[Space; 2],
        k: usize,
        transferred: bool,
    ) -> Vec<Candidate> {
        let (pairs, list) = if transferred {
            (&self.transferred_pairs, &self.transferred)
        } else {
            (&self.procedure_pairs, &self.procedures)
        };
        let Some(idx) = pairs.get(&pair_key(s, spaces)) else {
            return Vec::new();
        };
        idx.nearest(&self.normalise(s, goal), k)
            .into_iter()
            .map(|n| {
                let d = n.dist2.sqrt();
                let len = list[n.item as usize].len;
                Candidate {
                    id: n.item,
                    distance: d,
                    len,
                    perf: d * self.gamma.powf(len as f64),
                    outcome: n.point,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn memory() -> Memory {
        let unit = |s: Space| Bounds::new(&vec![0.0; s.dims()], &vec![1.0; s.dims()]);
        Memory::new(Space::ALL.map(unit), 1.2)
    }

    fn procedure(spaces: [Space; 2], reached: [f64; 2]) -> ProcedureRecord {
        let mut outcomes = Outcomes::default();
        outcomes.set(Space::Omega1, Some(Outcome::new(&reached)));
        ProcedureRecord {
            procedure: Procedure {
                subgoals: spaces.map(|s| vec![0.5; s.dims()]),
                spaces,
            },
            len: 2,
            outcomes,
        }
    }

    /// The nearest distance to an outcome stored exactly is 0 without a search, and any other
    /// is the tree's: a brute force over what was stored, before and after a restore.
    #[test]
    fn the_nearest_distance_is_the_brute_force_one() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let mut m = memory();
        let mut stored: Vec<[f64; 2]> = Vec::new();
        let action = Action::new(2, vec![0.0; 2]).unwrap();
        for _ in 0..300 {
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let mut o = Outcomes::default();
            o.set(Space::Omega0, Some(Outcome::new(&p)));
            m.add_episode(&action, &[o]);
            stored.push(p);
        }
        let brute = |q: &[f64; 2]| {
            (stored.iter())
                .map(|p| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min)
        };
        for i in 0..200 {
            let q = if i % 2 == 0 {
                stored[rng.random_range(0..stored.len())]
            } else {
                [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)]
            };
            let got = m.nearest_distance(Space::Omega0, &q).unwrap();
            assert!((got - brute(&q)).abs() < 1e-12, "{q:?}: {got}");
        }
        assert_eq!(m.nearest_distance(Space::Omega1, &[0.5, 0.5]), None);
    }

    /// The action store gives each episode's prefixes, across its chunks too, and a checkpoint
    /// gets from it the bytes of the vector of actions it replaced (what checkpoints written
    /// before it hold).
    #[test]
    fn the_action_store_is_written_as_a_vector_of_actions() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut actions = vec![
            Action::new(2, vec![0.1, -0.2]).unwrap(),
            Action::new(2, vec![0.3, 0.4, 0.5, -1.0]).unwrap(),
            Action::new(3, vec![1.0, 0.0, 0.5]).unwrap(),
        ];
        // Enough to fill three chunks, and one action longer than a chunk.
        for i in 0..12_000 {
            let len = if i == 7_000 {
                ActionStore::CHUNK
            } else {
                rng.random_range(1..=4)
            };
            let params = (0..len * 7).map(|_| rng.random_range(-1.0..=1.0)).collect();
            actions.push(Action::new(7, params).unwrap());
        }
        let mut store = ActionStore::default();
        for a in &actions {
            store.push(a);
        }
        assert!(store.chunks.len() >= 4, "{} chunks", store.chunks.len());
        for (i, a) in actions.iter().enumerate() {
            assert_eq!(store.get(i), (a.dim(), a.params()), "episode {i}");
        }
        let config = bincode::config::standard();
        assert_eq!(
            bincode::serde::encode_to_vec(ActionsRef(&store), config).unwrap(),
            bincode::serde::encode_to_vec(&actions, config).unwrap()
        );
        assert_eq!(store.prefix(1, 1), Action::new(2, vec![0.3, 0.4]).unwrap());
        assert_eq!(store.prefix(1, 2), actions[1]);
        assert_eq!(store.prefix_params(1, 9), actions[1].params());
        assert_eq!(store.prefix(2, 1), actions[2]);
        assert_eq!(store.prefix_params(0, 1), actions[0].params());
    }

    /// Outcomes asked about that were never stored turn the look-up in `shortest` off for their
    /// space (every 64th still tries it): the stored ones asked about then are found by the
    /// search, at the same distance, 0, and any other at the brute force's.
    #[test]
    fn the_nearest_distance_is_the_same_with_the_look_up_skipped() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut m = memory();
        let action = Action::new(2, vec![0.0; 2]).unwrap();
        let mut stored: Vec<[f64; 2]> = Vec::new();
        for _ in 0..500 {
            let p = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let mut o = Outcomes::default();
            o.set(Space::Omega0, Some(Outcome::new(&p)));
            m.add_episode(&action, [&o]);
            stored.push(p);
        }
        let brute = |q: &[f64; 2]| {
            (stored.iter())
                .map(|p| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min)
        };
        for _ in 0..200 {
            let q = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
            let got = m.nearest_distance(Space::Omega0, &q).unwrap();
            assert!((got - brute(&q)).abs() < 1e-12, "{q:?}: {got}");
        }
        for p in &stored[..100] {
            let got = m.nearest_distance(Space::Omega0, p).unwrap();
            assert_eq!(got.to_bits(), 0.0f64.to_bits(), "{p:?}: {got}");
        }
        let tally = m.shortcuts[Space::Omega0.index()].get();
        assert!(
            tally.asked == 300 && tally.tried < 100,
            "the look-up was skipped: {tally:?}"
        );
    }

    /// A procedure's regression neighbours share its pair of spaces, come from the source asked
    /// (own or transferred), nearest first, and a restored memory finds the same.
    #[test]
    fn procedure_neighbours_share_the_pair_and_survive_a_restore() {
        use Space::*;
        let mut m = memory();
        let pairs = [[Omega0, Omega0], [Omega0, Omega2], [Omega0, Omega0]];
        for i in 0..30 {
            let r = procedure(pairs[i % 3], [i as f64 / 30.0, 0.5]);
            m.add_procedure(r.procedure, r.len, r.outcomes);
        }
        m.add_transferred(procedure([Omega0, Omega2], [0.5, 0.5]));
        let near = |m: &Memory, tr: bool| -> Vec<u32> {
            m.nearest_procedures_of_pair(Omega1, &[0.5, 0.5], &[Omega0, Omega2], 4, tr)
                .iter()
                .map(|c| c.id)
                .collect()
        };
        assert_eq!(near(&m, false), vec![16, 13, 19, 10]);
        assert_eq!(near(&m, true), vec![0]);
        assert!(m
            .nearest_procedures_of_pair(Omega1, &[0.5, 0.5], &[Omega2, Omega0], 4, false)
            .is_empty());
        let bytes = bincode::serde::encode_to_vec(m.state(), bincode::config::standard()).unwrap();
        let (state, _): (MemoryState, _) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
        let mut restored = memory();
        restored.restore(state, 14).unwrap();
        assert_eq!(near(&restored, false), near(&m, false));
    }

    /// A checkpoint whose record is a step its episode does not have, or of an episode it does
    /// not have, is refused by name; the records it does have restore.
    #[test]
    fn a_record_beyond_its_episode_is_refused() {
        let mut m = memory();
        let action = Action::new(2, vec![0.1, 0.2, 0.3, 0.4]).unwrap();
        let mut o = Outcomes::default();
        o.set(Space::Omega0, Some(Outcome::new(&[0.5, 0.5])));
        m.add_episode(&action, [&o, &o]);
        let config = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(m.state(), config).unwrap();
        let state =
            || -> MemoryState { bincode::serde::decode_from_slice(&bytes, config).unwrap().0 };
        assert!(memory().restore(state(), 2).is_ok());
        for (record, bad) in [
            (1, Record { episode: 0, len: 3 }),
            (0, Record { episode: 1, len: 1 }),
        ] {
            let mut s = state();
            s.records[record] = bad;
            match memory().restore(s, 2) {
                Err(StateError::MissingStep { record: r, .. }) => assert_eq!(r, record),
                other => panic!("{bad:?}: {other:?}"),
            }
        }
    }
}
