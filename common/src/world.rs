//! The world: an embodiment and the interactive table. Every episode starts from the reset state
//! (the arm at its start pose, the objects at their initial places) and runs an action's
//! primitives in turn; the table is refreshed after every primitive.

use crate::action::Action;
use crate::embodiment::{Embodiment, PrimitiveEnd, Trajectory};
use crate::error::WorldError;
use crate::outcome::{Bounds, Outcomes, Space};
use crate::table::{Blocked, CancelRule, TableConfig, TableState, TouchEffect};
use rand::RngCore;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Why a primitive reached no outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cancel {
    /// The arm collided with the table, its body or the floor.
    Collision,
    /// The table blocked the touch.
    Blocked(Blocked),
    /// An earlier primitive of the action was cancelled.
    Earlier,
    /// A later primitive of the action was cancelled, which cancels the whole action
    /// ([`CancelRule::WholeAction`]).
    Later,
}

/// The state after one primitive of an action.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub touch: Option<[f64; 2]>,
    pub effect: Option<TouchEffect>,
    pub cancelled: Option<Cancel>,
    /// Object centres after this primitive (blue, green).
    pub objects: Vec<[f64; 2]>,
    /// Every outcome reached so far in the setup's spaces (none when cancelled).
    pub outcomes: Outcomes,
}

/// One executed action, a step per primitive.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub steps: Vec<Step>,
}

impl Episode {
    /// The steps that reached their outcomes: those before the first cancelled one.
    pub fn completed(&self) -> &[Step] {
        let n = self
            .steps
            .iter()
            .position(|s| s.cancelled.is_some())
            .unwrap_or(self.steps.len());
        &self.steps[..n]
    }

    /// What the whole action reached: the last completed step's outcomes.
    pub fn final_outcomes(&self) -> Outcomes {
        self.completed()
            .last()
            .map(|s| s.outcomes)
            .unwrap_or_default()
    }

    /// How many primitives the arm ran: up to and including the one cancelled by a collision or
    /// a block (the steps a whole-action cancel marks before it ran too).
    pub fn primitives_run(&self) -> usize {
        self.steps
            .iter()
            .position(|s| matches!(s.cancelled, Some(Cancel::Collision | Cancel::Blocked(_))))
            .map_or(self.steps.len(), |n| n + 1)
    }

    pub fn collided(&self) -> bool {
        self.steps
            .iter()
            .any(|s| s.cancelled == Some(Cancel::Collision))
    }
}

/// An embodiment, a table and the outcome spaces the learner is given.
#[derive(Debug, Clone)]
pub struct World {
    embodiment: Arc<dyn Embodiment>,
    table: TableConfig,
    spaces: Vec<Space>,
}

impl World {
    pub fn new(embodiment: Arc<dyn Embodiment>, table: TableConfig, spaces: Vec<Space>) -> Self {
        World {
            embodiment,
            table,
            spaces,
        }
    }

    /// This world under another [`CancelRule`] (to compare the rules on the same setup).
    pub fn with_cancel_rule(mut self, rule: CancelRule) -> World {
        self.table.cancel_rule = rule;
        self
    }

    pub fn embodiment(&self) -> &dyn Embodiment {
        self.embodiment.as_ref()
    }

    pub fn table(&self) -> &TableConfig {
        &self.table
    }

    /// The outcome spaces of this setup, in order.
    pub fn spaces(&self) -> &[Space] {
        &self.spaces
    }

    pub fn has_space(&self, s: Space) -> bool {
        self.spaces.contains(&s)
    }

    pub fn bounds(&self, s: Space) -> Bounds {
        self.table.bounds(s)
    }

    pub fn primitive_dim(&self) -> usize {
        self.embodiment.primitive_dim()
    }

    /// Executes an action from the reset state.
    pub fn execute(&self, action: &Action, rng: &mut dyn RngCore) -> Result<Episode, WorldError> {
        self.run(action, rng, None)
    }

    /// Executes an action and returns the joint trajectory of every primitive too.
    pub fn execute_traced(
        &self,
        action: &Action,
        rng: &mut dyn RngCore,
    ) -> Result<(Episode, Vec<Trajectory>), WorldError> {
        let mut traces = Vec::with_capacity(action.len());
        let ep = self.run(action, rng, Some(&mut traces))?;
        Ok((ep, traces))
    }

    fn run(
        &self,
        action: &Action,
        rng: &mut dyn RngCore,
        mut traces: Option<&mut Vec<Trajectory>>,
    ) -> Result<Episode, WorldError> {
        let dim = self.primitive_dim();
        if action.dim() != dim {
            return Err(WorldError::PrimitiveSize {
                index: 0,
                got: action.dim(),
                expected: dim,
            });
        }
        let mut q = self.embodiment.start_state();
        let mut table = TableState::new(&self.table);
        let mut steps = Vec::with_capacity(action.len());
        let mut cancelled = false;
        for prim in action.primitives() {
            if cancelled {
                steps.push(self.cancelled_step(&table, Cancel::Earlier));
                continue;
            }
            let mut trace = traces.as_ref().map(|_| Trajectory::new());
            let end = self
                .embodiment
                .run_primitive(&mut q, prim, rng, trace.as_mut());
            if let (Some(ts), Some(t)) = (traces.as_deref_mut(), trace) {
                ts.push(t);
            }
            let step = self.step_after(&mut table, end);
            cancelled = step.cancelled.is_some();
            steps.push(step);
        }
        Ok(self.episode(steps))
    }

    /// The episode of an action's steps, under the table's [`CancelRule`]: with the paper's, a
    /// cancelled primitive also takes their outcomes from the steps before it. Every maker of
    /// episodes (the simulator, a physical robot's driver) ends here.
    pub fn episode(&self, mut steps: Vec<Step>) -> Episode {
        let first = steps.iter().position(|s| s.cancelled.is_some());
        if let (CancelRule::WholeAction, Some(n)) = (self.table.cancel_rule, first) {
            for s in &mut steps[..n] {
                s.cancelled = Some(Cancel::Later);
                s.outcomes = Outcomes::default();
            }
        }
        Episode { steps }
    }

    /// The table's rules applied to how one primitive ended: the step it makes, `table` updated
    /// (a touch picks, places or maintains; a blocked touch or a collision changes nothing).
    /// [`World::execute`] and the table process of a physical robot both make their steps here.
    pub fn step_after(&self, table: &mut TableState, end: PrimitiveEnd) -> Step {
        match end {
            PrimitiveEnd::Collision => self.cancelled_step(table, Cancel::Collision),
            PrimitiveEnd::Air => Step {
                touch: None,
                effect: None,
                cancelled: None,
                objects: table.objects.clone(),
                outcomes: self.filter(table.outcomes()),
            },
            PrimitiveEnd::Touch(p) => match table.touch(&self.table, p) {
                Ok(effect) => Step {
                    touch: Some(p),
                    effect: Some(effect),
                    cancelled: None,
                    objects: table.objects.clone(),
                    outcomes: self.filter(table.outcomes()),
                },
                Err(b) => Step {
                    touch: Some(p),
                    ..self.cancelled_step(table, Cancel::Blocked(b))
                },
            },
        }
    }

    /// A step that reached nothing, for `why`.
    pub fn cancelled_step(&self, table: &TableState, why: Cancel) -> Step {
        Step {
            touch: None,
            effect: None,
            cancelled: Some(why),
            objects: table.objects.clone(),
            outcomes: Outcomes::default(),
        }
    }

    fn filter(&self, mut o: Outcomes) -> Outcomes {
        for s in Space::ALL {
            if !self.has_space(s) {
                o.set(s, None);
            }
        }
        o
    }
}
