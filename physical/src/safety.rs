//! Every joint reference is checked against the URDF's joint and velocity limits before it is
//! sent (docs/physical-robot.md, "Safety"): a refused reference is never on the wire.

use crate::config::SafetyFile;
use common::robot::JointLimits;
use thiserror::Error;

/// Why a reference was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SafetyError {
    #[error("joint {joint} reference {value:.4} rad is outside [{lower:.4}, {upper:.4}] (URDF limits less the margin)")]
    Position {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("joint {joint} would move at {speed:.3} rad/s, over {limit:.3} (URDF velocity limit x velocity_fraction)")]
    Velocity {
        joint: usize,
        speed: f64,
        limit: f64,
    },
    #[error("a reference of {got} joints for an arm of {expected}")]
    Size { got: usize, expected: usize },
    #[error("joint {joint} reference is not a finite number")]
    NotFinite { joint: usize },
}

/// The limits of one arm, less the configured margins.
#[derive(Debug, Clone)]
pub struct Limits {
    lower: Vec<f64>,
    upper: Vec<f64>,
    speed: Vec<f64>,
}

impl Limits {
    pub fn new(urdf: &[JointLimits], s: &SafetyFile) -> Limits {
        Limits {
            lower: urdf
                .iter()
                .map(|l| l.lower + s.position_margin_rad)
                .collect(),
            upper: urdf
                .iter()
                .map(|l| l.upper - s.position_margin_rad)
                .collect(),
            speed: urdf
                .iter()
                .map(|l| l.velocity * s.velocity_fraction)
                .collect(),
        }
    }

    /// Joint j's speed limit (rad/s).
    pub fn speed(&self, j: usize) -> f64 {
        self.speed[j]
    }

    /// The slowest joint's speed limit (rad/s).
    pub fn min_speed(&self) -> f64 {
        self.speed.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// A pose within the joint ranges.
    pub fn check_pose(&self, q: &[f64]) -> Result<(), SafetyError> {
        if q.len() != self.lower.len() {
            return Err(SafetyError::Size {
                got: q.len(),
                expected: self.lower.len(),
            });
        }
        for (j, &v) in q.iter().enumerate() {
            if !v.is_finite() {
                return Err(SafetyError::NotFinite { joint: j });
            }
            if v < self.lower[j] || v > self.upper[j] {
                return Err(SafetyError::Position {
                    joint: j,
                    value: v,
                    lower: self.lower[j],
                    upper: self.upper[j],
                });
            }
        }
        Ok(())
    }

    /// A move from `a` to `b` in `dt` seconds within the velocity limits (and `b` within range).
    pub fn check_step(&self, a: &[f64], b: &[f64], dt: f64) -> Result<(), SafetyError> {
        self.check_pose(b)?;
        for (j, (x, y)) in a.iter().zip(b).enumerate() {
            let speed = (y - x).abs() / dt;
            // A relative slack of 1e-9 so that a path planned at the limit passes.
            if speed > self.speed[j] * (1.0 + 1e-9) {
                return Err(SafetyError::Velocity {
                    joint: j,
                    speed,
                    limit: self.speed[j],
                });
            }
        }
        Ok(())
    }

    /// A whole stream of references, one per `dt`, starting from `from`. Returns the index of
    /// the first refused reference with its reason.
    pub fn check_path(
        &self,
        from: &[f64],
        path: &[Vec<f64>],
        dt: f64,
    ) -> Result<(), (usize, SafetyError)> {
        let mut prev = from;
        for (i, q) in path.iter().enumerate() {
            self.check_step(prev, q, dt).map_err(|e| (i, e))?;
            prev = q;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        let urdf = vec![
            JointLimits {
                lower: -1.0,
                upper: 1.0,
                velocity: 2.0,
            };
            2
        ];
        Limits::new(
            &urdf,
            &SafetyFile {
                velocity_fraction: 0.5,
                position_margin_rad: 0.1,
                watchdog_ms: 100.0,
                connect_timeout_ms: 1000.0,
                divergence_rad: 0.3,
            },
        )
    }

    #[test]
    fn references_beyond_a_limit_are_refused() {
        let l = limits();
        assert!(l.check_pose(&[0.89, -0.89]).is_ok());
        assert!(matches!(
            l.check_pose(&[0.95, 0.0]),
            Err(SafetyError::Position { joint: 0, .. })
        ));
        assert!(matches!(
            l.check_pose(&[0.0, f64::NAN]),
            Err(SafetyError::NotFinite { joint: 1 })
        ));
        assert!(l.check_pose(&[0.0]).is_err());
        // 1 rad/s allowed: 0.004 rad in 4 ms passes, 0.005 does not.
        assert!(l.check_step(&[0.0, 0.0], &[0.004, 0.0], 0.004).is_ok());
        assert!(matches!(
            l.check_step(&[0.0, 0.0], &[0.0, -0.005], 0.004),
            Err(SafetyError::Velocity { joint: 1, .. })
        ));
        let path = vec![vec![0.002, 0.0], vec![0.004, 0.0], vec![0.02, 0.0]];
        assert_eq!(l.check_path(&[0.0, 0.0], &path, 0.004).unwrap_err().0, 2);
    }
}
