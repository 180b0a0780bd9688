//! The teachers of the paper: see the learner issue.
