//! Actions: sequences of primitives of any length k >= 1. Each primitive is a vector of parameters
//! normalised to [-1, 1]; its size is the embodiment's (14 for a YuMi arm: goal and weight per joint).

use crate::error::WorldError;
use serde::{Deserialize, Serialize};

/// A sequence of primitives stored flat: `params.len() == k * dim`. No maximum length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    dim: usize,
    params: Vec<f64>,
}

/// The action file format: `{"primitives": [[p1, ..., pn], ...]}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionFile {
    pub primitives: Vec<Vec<f64>>,
}

impl ActionFile {
    /// Reads an action file of at most [`crate::config::MAX_ACTION_FILE_BYTES`] into an action of
    /// primitives of `dim` parameters, checked like [`Action::from_primitives`] (JSON has no NaN;
    /// a number too big for an f64 is refused by the parser).
    pub fn load(path: &std::path::Path, dim: usize) -> Result<Action, crate::ConfigError> {
        use crate::ConfigError;
        let bytes = crate::config::read_limited(path, crate::config::MAX_ACTION_FILE_BYTES)
            .map_err(|source| ConfigError::Read {
                file: path.to_path_buf(),
                source,
            })?;
        let file: ActionFile = serde_json::from_slice(&bytes).map_err(|e| ConfigError::Parse {
            file: path.to_path_buf(),
            message: format!("not an action file: {e}"),
        })?;
        Action::from_primitives(dim, &file.primitives)
            .map_err(|e| ConfigError::invalid(path, "primitives", e.to_string()))
    }
}

impl Action {
    /// An action from flat parameters, checked: whole primitives, finite, within [-1, 1].
    pub fn new(dim: usize, params: Vec<f64>) -> Result<Self, WorldError> {
        if params.is_empty() || dim == 0 {
            return Err(WorldError::Empty);
        }
        if !params.len().is_multiple_of(dim) {
            return Err(WorldError::RaggedAction {
                len: params.len(),
                dim,
            });
        }
        let a = Action { dim, params };
        a.validate()?;
        Ok(a)
    }

    /// An action from a list of primitives, each checked against `dim`.
    pub fn from_primitives(dim: usize, primitives: &[Vec<f64>]) -> Result<Self, WorldError> {
        if primitives.is_empty() {
            return Err(WorldError::Empty);
        }
        let mut params = Vec::with_capacity(primitives.len() * dim);
        for (index, p) in primitives.iter().enumerate() {
            if p.len() != dim {
                return Err(WorldError::PrimitiveSize {
                    index,
                    got: p.len(),
                    expected: dim,
                });
            }
            params.extend_from_slice(p);
        }
        Action::new(dim, params)
    }

    fn validate(&self) -> Result<(), WorldError> {
        for (i, &v) in self.params.iter().enumerate() {
            let (index, param) = (i / self.dim, i % self.dim);
            if !v.is_finite() {
                return Err(WorldError::NotFinite {
                    index,
                    param,
                    value: v,
                });
            }
            if !(-1.0..=1.0).contains(&v) {
                return Err(WorldError::OutOfRange {
                    index,
                    param,
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// Parameters per primitive.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of primitives k.
    pub fn len(&self) -> usize {
        self.params.len() / self.dim
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    pub fn primitive(&self, i: usize) -> &[f64] {
        &self.params[i * self.dim..(i + 1) * self.dim]
    }

    pub fn primitives(&self) -> impl Iterator<Item = &[f64]> {
        self.params.chunks_exact(self.dim)
    }

    /// All parameters, flat.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// The parameters of the first `n` primitives ([`Action::prefix`]'s, without a copy).
    pub fn prefix_params(&self, n: usize) -> &[f64] {
        &self.params[..n.min(self.len()) * self.dim]
    }

    /// The first `n` primitives.
    pub fn prefix(&self, n: usize) -> Action {
        Action {
            dim: self.dim,
            params: self.prefix_params(n).to_vec(),
        }
    }

    /// This action with `f` of each parameter in its place, checked as [`Action::new`] checks
    /// (in place: no allocation).
    pub fn map_params(mut self, mut f: impl FnMut(f64) -> f64) -> Result<Action, WorldError> {
        for p in &mut self.params {
            *p = f(*p);
        }
        self.validate()?;
        Ok(self)
    }

    /// This action followed by `other` (same primitive size).
    pub fn concat(&self, other: &Action) -> Action {
        debug_assert_eq!(self.dim, other.dim);
        let mut params = self.params.clone();
        params.extend_from_slice(&other.params);
        Action {
            dim: self.dim,
            params,
        }
    }

    pub fn to_file(&self) -> ActionFile {
        ActionFile {
            primitives: self.primitives().map(|p| p.to_vec()).collect(),
        }
    }
}
