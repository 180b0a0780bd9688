//! The learner agents (SGIM-PB and its relatives): see the learner issue.
