//! Outcome spaces Omega0..Omega5 (docs/design.md#outcome-spaces-and-distances): what the robot's actions do to the table.
//!
//! Distances between outcomes are Euclidean in coordinates normalised to [0, 1] per dimension by
//! the space's bounds.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Largest outcome dimension of any space.
pub const MAX_DIMS: usize = 4;
/// Number of outcome spaces.
pub const N_SPACES: usize = 6;

/// One outcome space of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Space {
    /// Last position touched on the table (x0, y0).
    Omega0,
    /// Blue object's position (x1, y1), once moved.
    Omega1,
    /// Green object's position (x2, y2), once moved.
    Omega2,
    /// Both positions (x1, y1, x2, y2), once both moved.
    Omega3,
    /// Burst sound (f, l, b).
    Omega4,
    /// Maintained sound (f, l, b, t): physical setup only.
    Omega5,
}

impl Space {
    pub const ALL: [Space; N_SPACES] = [
        Space::Omega0,
        Space::Omega1,
        Space::Omega2,
        Space::Omega3,
        Space::Omega4,
        Space::Omega5,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<Space> {
        Space::ALL.get(i).copied()
    }

    pub fn dims(self) -> usize {
        match self {
            Space::Omega0 | Space::Omega1 | Space::Omega2 => 2,
            Space::Omega3 | Space::Omega5 => 4,
            Space::Omega4 => 3,
        }
    }

    pub fn name(self) -> &'static str {
        ["omega0", "omega1", "omega2", "omega3", "omega4", "omega5"][self.index()]
    }

    /// Parses `omega0`..`omega5`.
    pub fn parse(name: &str) -> Option<Space> {
        Space::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A point of one outcome space, stored inline (no allocation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    len: u8,
    v: [f64; MAX_DIMS],
}

impl Outcome {
    /// An outcome from its coordinates (at most [`MAX_DIMS`]).
    pub fn new(values: &[f64]) -> Outcome {
        assert!(
            values.len() <= MAX_DIMS,
            "outcomes have at most {MAX_DIMS} dimensions"
        );
        let mut v = [0.0; MAX_DIMS];
        v[..values.len()].copy_from_slice(values);
        Outcome {
            len: values.len() as u8,
            v,
        }
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.v[..self.len as usize]
    }

    pub fn len(&self) -> usize {
        self.len as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// What an action has reached so far, in every space: `None` where it has reached nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcomes([Option<Outcome>; N_SPACES]);

impl Outcomes {
    pub fn get(&self, s: Space) -> Option<&Outcome> {
        self.0[s.index()].as_ref()
    }

    pub fn set(&mut self, s: Space, o: Option<Outcome>) {
        self.0[s.index()] = o;
    }

    /// The spaces reached, with their outcomes, in space order.
    pub fn iter(&self) -> impl Iterator<Item = (Space, &Outcome)> {
        self.0
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.as_ref().map(|o| (Space::ALL[i], o)))
    }

    pub fn is_empty(&self) -> bool {
        self.0.iter().all(Option::is_none)
    }
}

/// Bounds of one outcome space, used to normalise its coordinates to [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub low: [f64; MAX_DIMS],
    pub high: [f64; MAX_DIMS],
    pub dims: usize,
}

impl Bounds {
    pub fn new(low: &[f64], high: &[f64]) -> Bounds {
        assert_eq!(low.len(), high.len());
        let mut b = Bounds {
            low: [0.0; MAX_DIMS],
            high: [1.0; MAX_DIMS],
            dims: low.len(),
        };
        b.low[..low.len()].copy_from_slice(low);
        b.high[..high.len()].copy_from_slice(high);
        b
    }

    /// Coordinates normalised to [0, 1] (outside for points beyond the bounds).
    pub fn normalise(&self, x: &[f64]) -> [f64; MAX_DIMS] {
        let mut n = [0.0; MAX_DIMS];
        for i in 0..self.dims {
            n[i] = (x[i] - self.low[i]) / (self.high[i] - self.low[i]);
        }
        n
    }

    /// Coordinates from normalised ones.
    pub fn denormalise(&self, n: &[f64]) -> [f64; MAX_DIMS] {
        let mut x = [0.0; MAX_DIMS];
        for i in 0..self.dims {
            x[i] = self.low[i] + n[i] * (self.high[i] - self.low[i]);
        }
        x
    }

    /// Normalised Euclidean distance.
    pub fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        (0..self.dims)
            .map(|i| {
                let d = (a[i] - b[i]) / (self.high[i] - self.low[i]);
                d * d
            })
            .sum::<f64>()
            .sqrt()
    }

    /// Whether `x` lies within the bounds (up to `eps` in normalised units).
    pub fn contains(&self, x: &[f64], eps: f64) -> bool {
        let n = self.normalise(x);
        n[..self.dims].iter().all(|&v| v >= -eps && v <= 1.0 + eps)
    }
}
