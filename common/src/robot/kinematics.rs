//! Forward kinematics of a serial chain: the pose of every link for a vector of joint angles.

use crate::dmp::{Lane, LANES};
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};

/// A link's pose as a rotation matrix and a position: cheaper to chain than quaternions, and the
/// matrix's columns are the link's axes (what a Jacobian needs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub rot: Matrix3<f64>,
    pub pos: Vector3<f64>,
}

impl Frame {
    pub fn identity() -> Frame {
        Frame {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }

    pub fn from_isometry(iso: &Isometry3<f64>) -> Frame {
        Frame {
            rot: *iso.rotation.to_rotation_matrix().matrix(),
            pos: iso.translation.vector,
        }
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        let r = Rotation3::from_matrix_unchecked(self.rot);
        Isometry3::from_parts(
            Translation3::from(self.pos),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    /// This frame followed by `local` (a pose given in this frame).
    pub fn then(&self, local: &Frame) -> Frame {
        Frame {
            rot: self.rot * local.rot,
            pos: self.pos + self.rot * local.pos,
        }
    }

    /// A point given in this frame, in the base frame.
    pub fn point(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.pos + self.rot * local
    }
}

/// The shape of a constant rotation B (a joint's origin), for chaining R B with only the
/// products that can change a sum. R B is summed column by column as nalgebra does it,
/// (R0 b0j + R1 b1j) + R2 b2j: a term whose factor is exactly 0 adds a zero, one whose factor is
/// exactly 1 is the column itself, so leaving them out gives the same bits (a zero's sign
/// aside). URDF origins are mostly quarter turns about x: the first row and column are those of
/// the identity.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Identity,
    /// [[1, 0, 0], [0, b11, b12], [0, b21, b22]].
    AboutX,
    General,
}

impl Shape {
    fn of(b: &Matrix3<f64>) -> Shape {
        let e0 = b[(0, 0)] == 1.0
            && b[(1, 0)] == 0.0
            && b[(2, 0)] == 0.0
            && b[(0, 1)] == 0.0
            && b[(0, 2)] == 0.0;
        if !e0 {
            Shape::General
        } else if b[(1, 1)] == 1.0 && b[(2, 2)] == 1.0 && b[(1, 2)] == 0.0 && b[(2, 1)] == 0.0 {
            Shape::Identity
        } else {
            Shape::AboutX
        }
    }

    /// `pose` followed by `local`, whose rotation has this shape: [`Frame::then`], bit for bit.
    #[inline(always)]
    fn then(&self, pose: &Frame, local: &Frame) -> Frame {
        let r = &pose.rot;
        let rot = match self {
            Shape::General => r * local.rot,
            Shape::Identity => *r,
            Shape::AboutX => {
                let b = &local.rot;
                let (c0, c1, c2) = (r.column(0), r.column(1), r.column(2));
                Matrix3::from_columns(&[
                    c0.into_owned(),
                    c1 * b[(1, 1)] + c2 * b[(2, 1)],
                    c1 * b[(1, 2)] + c2 * b[(2, 2)],
                ])
            }
        };
        Frame {
            rot,
            pos: pose.pos + r * local.pos,
        }
    }
}

/// A joint's range and speed limit, from the URDF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
}

#[derive(Debug, Clone)]
pub enum JointKind {
    Fixed,
    Revolute {
        axis: Unit<Vector3<f64>>,
        limits: JointLimits,
    },
}

impl JointKind {
    fn is_z(&self) -> bool {
        matches!(self, JointKind::Revolute { axis, .. } if (axis.into_inner() - Vector3::z()).norm() < 1e-12)
    }
}

/// One joint of a chain, with the link it moves.
#[derive(Debug, Clone)]
pub struct ChainJoint {
    pub name: String,
    pub child_link: String,
    pub origin: Isometry3<f64>,
    pub kind: JointKind,
}

/// A serial chain from a base link to a tip link. Joint values are given for its movable joints
/// only, in chain order.
#[derive(Debug, Clone)]
pub struct Chain {
    pub base: String,
    pub tip: String,
    joints: Vec<ChainJoint>,
    /// Each joint's origin as a frame, its rotation's shape, and whether the joint turns about
    /// its own z (the fast path).
    origins: Vec<(Frame, Shape, bool)>,
    dof: usize,
}

impl Chain {
    pub fn new(base: String, tip: String, joints: Vec<ChainJoint>) -> Self {
        let dof = joints
            .iter()
            .filter(|j| matches!(j.kind, JointKind::Revolute { .. }))
            .count();
        let origins = joints
            .iter()
            .map(|j| {
                let f = Frame::from_isometry(&j.origin);
                (f, Shape::of(&f.rot), j.kind.is_z())
            })
            .collect();
        Chain {
            base,
            tip,
            joints,
            origins,
            dof,
        }
    }

    /// Number of movable joints.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Every joint of the chain, fixed ones included.
    pub fn joints(&self) -> &[ChainJoint] {
        &self.joints
    }

    /// Names of the movable joints, in chain order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.movable().map(|j| j.name.as_str()).collect()
    }

    /// Limits of the movable joints, in chain order.
    pub fn limits(&self) -> Vec<JointLimits> {
        self.movable()
            .map(|j| match j.kind {
                JointKind::Revolute { limits, .. } => limits,
                JointKind::Fixed => unreachable!("movable() yields revolute joints only"),
            })
            .collect()
    }

    fn movable(&self) -> impl Iterator<Item = &ChainJoint> {
        self.joints
            .iter()
            .filter(|j| matches!(j.kind, JointKind::Revolute { .. }))
    }

    /// The movable joints as (index in [`Chain::joints`], axis in their own frame), chain order:
    /// what a Jacobian needs.
    pub fn movable_axes(&self) -> Vec<(usize, Vector3<f64>)> {
        self.joints
            .iter()
            .enumerate()
            .filter_map(|(k, j)| match &j.kind {
                JointKind::Revolute { axis, .. } => Some((k, axis.into_inner())),
                JointKind::Fixed => None,
            })
            .collect()
    }

    /// Index in [`Chain::joints`] of the joint whose child is `link`; `None` for the base.
    pub fn link_index(&self, link: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.child_link == link)
    }

    /// Poses in the base frame of every joint's child link, written into `frames`
    /// (one per entry of [`Chain::joints`]). `q` holds the movable joints' angles.
    pub fn link_poses(&self, q: &[f64], frames: &mut [Frame]) {
        let (mut sin, mut cos) = ([0.0; 16], [1.0; 16]);
        if q.len() <= sin.len() {
            for ((s, c), a) in sin.iter_mut().zip(&mut cos).zip(q) {
                (*s, *c) = a.sin_cos();
            }
            self.link_poses_trig(q, &sin[..q.len()], &cos[..q.len()], frames);
        } else {
            let (sin, cos): (Vec<f64>, Vec<f64>) = q.iter().map(|a| a.sin_cos()).unzip();
            self.link_poses_trig(q, &sin, &cos, frames);
        }
    }

    /// [`Chain::link_poses`] with the angles' sines and cosines given, for callers that update
    /// them incrementally along a trajectory (see [`advance_sin_cos`]).
    #[inline(always)]
    pub fn link_poses_trig(&self, q: &[f64], sin: &[f64], cos: &[f64], frames: &mut [Frame]) {
        debug_assert_eq!(q.len(), self.dof);
        debug_assert!(sin.len() >= self.dof && cos.len() >= self.dof);
        debug_assert_eq!(frames.len(), self.joints.len());
        let mut pose = Frame::identity();
        let mut qi = 0;
        for ((joint, (origin, shape, about_z)), frame) in
            self.joints.iter().zip(&self.origins).zip(frames.iter_mut())
        {
            pose = shape.then(&pose, origin);
            if let JointKind::Revolute { axis, .. } = &joint.kind {
                let angle = q[qi];
                let (s, c) = (sin[qi], cos[qi]);
                qi += 1;
                if *about_z {
                    // R Rz(q): only the first two columns change.
                    let c0 = pose.rot.column(0).into_owned();
                    let c1 = pose.rot.column(1).into_owned();
                    pose.rot.set_column(0, &(c0 * c + c1 * s));
                    pose.rot.set_column(1, &(c1 * c - c0 * s));
                } else {
                    pose.rot *= Rotation3::from_axis_angle(axis, angle).matrix();
                }
            }
            *frame = pose;
        }
    }

    /// A buffer for [`Chain::link_poses`].
    pub fn frames_buf(&self) -> Vec<Frame> {
        vec![Frame::identity(); self.joints.len()]
    }

    /// Pose of the tip link in the base frame.
    pub fn tip_pose(&self, q: &[f64]) -> Isometry3<f64> {
        let mut frames = self.frames_buf();
        self.link_poses(q, &mut frames);
        frames
            .last()
            .copied()
            .unwrap_or_else(Frame::identity)
            .to_isometry()
    }

    /// Position of the tip in the base frame.
    pub fn tip_position(&self, q: &[f64]) -> Point3<f64> {
        self.tip_pose(q) * Point3::origin()
    }
}

/// The sines and cosines of angles `x`, one lane of four, from those of `prev` (`sin`, `cos`):
/// exact to rounding for steps |x - prev| < 0.2 by the angle-sum formulas with Taylor series of
/// the step (terms to its 9th power), a fresh `sin_cos` otherwise. Four times cheaper than
/// `sin_cos` for the small steps of a DMP, and vector arithmetic across the lane.
#[inline(always)]
pub fn advance_sin_cos(sin: &mut Lane, cos: &mut Lane, x: &Lane, prev: &Lane) {
    // Horner forms with constant coefficients: multiplications only.
    const S: [f64; 5] = [1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0];
    const C: [f64; 6] = [
        1.0,
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40320.0,
        -1.0 / 3628800.0,
    ];
    // Copies, so that the compiler sees that nothing aliases (and makes vector instructions
    // of the lane).
    let (x, prev, s0, c0) = (*x, *prev, *sin, *cos);
    let (mut ns, mut nc) = ([0.0; LANES], [0.0; LANES]);
    let mut far = false;
    for l in 0..LANES {
        let d = x[l] - prev[l];
        let d2 = d * d;
        let sd = d * (S[0] + d2 * (S[1] + d2 * (S[2] + d2 * (S[3] + d2 * S[4]))));
        let cd = C[0] + d2 * (C[1] + d2 * (C[2] + d2 * (C[3] + d2 * (C[4] + d2 * C[5]))));
        ns[l] = s0[l] * cd + c0[l] * sd;
        nc[l] = c0[l] * cd - s0[l] * sd;
        far |= d.abs() >= 0.2;
    }
    (*sin, *cos) = (ns, nc);
    if far {
        for l in 0..LANES {
            if (x[l] - prev[l]).abs() >= 0.2 {
                (sin[l], cos[l]) = x[l].sin_cos();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shaped products against nalgebra's, bit for bit, on random poses and the rotations
    /// of URDF origins (rpy quarter turns, as the shipped YuMi's), and a general one.
    #[test]
    // 1.570796 is the URDF's quarter turn (configs/robots/yumi.urdf), not pi / 2.
    #[allow(clippy::approx_constant)]
    fn shaped_chaining_is_nalgebras_bit_for_bit() {
        use nalgebra::UnitQuaternion;
        let rpys = [
            (1.570796, 0.0, 0.0),
            (-1.570796, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            (0.3, 0.0, 0.0),
            (1.570796, -1.570796, 0.0),
            (-0.9795, -0.5682, -2.3155),
        ];
        let mut shapes = Vec::new();
        let mut x: f64 = 0.1;
        let mut next = || {
            x = (x * 12.9898 + 0.233).sin() * 43758.5453;
            x -= x.floor();
            2.0 * x - 1.0
        };
        for (r, p, y) in rpys {
            let iso = Isometry3::from_parts(
                Translation3::new(0.03, 0.0, 0.1),
                UnitQuaternion::from_euler_angles(r, p, y),
            );
            let local = Frame::from_isometry(&iso);
            let shape = Shape::of(&local.rot);
            shapes.push(shape);
            for _ in 0..500 {
                let axis = Unit::new_normalize(Vector3::new(next(), next(), next()));
                let pose = Frame {
                    rot: *Rotation3::from_axis_angle(&axis, 3.0 * next()).matrix(),
                    pos: Vector3::new(next(), next(), next()),
                };
                let want = pose.then(&local);
                let got = shape.then(&pose, &local);
                let bits = |f: &Frame| -> Vec<u64> {
                    f.rot
                        .iter()
                        .chain(f.pos.iter())
                        .map(|v| (v + 0.0).to_bits())
                        .collect()
                };
                assert_eq!(bits(&got), bits(&want), "{shape:?} from rpy {r} {p} {y}");
            }
        }
        assert_eq!(
            shapes,
            [
                Shape::AboutX,
                Shape::AboutX,
                Shape::Identity,
                // Through a quaternion, 0.3 about x leaves a rounding off the first column.
                Shape::General,
                Shape::General,
                Shape::General
            ]
        );
    }

    #[test]
    fn advancing_sin_cos_matches_sin_cos() {
        let mut a: Lane = [0.3, -1.0, 2.0, 0.0];
        let (mut sin, mut cos) = (a.map(f64::sin), a.map(f64::cos));
        for i in 0..10_000 {
            let prev = a;
            for (l, x) in a.iter_mut().enumerate() {
                // Steps under 0.2, and one lane jumping now and then.
                let jump = if l == 3 && i % 100 == 0 { 1.0 } else { 0.0 };
                *x += 0.19 * ((i as f64) * 0.37 + l as f64).sin() + jump;
            }
            advance_sin_cos(&mut sin, &mut cos, &a, &prev);
        }
        for l in 0..LANES {
            let (s, c) = a[l].sin_cos();
            assert!(
                (sin[l] - s).abs() < 1e-12 && (cos[l] - c).abs() < 1e-12,
                "lane {l}: {} {} vs {s} {c}",
                sin[l],
                cos[l]
            );
        }
    }
}
