//! Joint order and units between our kinematic chain and ABB's EGM messages.
//!
//! Our chain (the URDF, docs/world.md#frame-and-chain-order) runs 1, 2, 7, 3, 4, 5, 6 in radians: YuMi's
//! seventh axis sits third. An IRB 14000 arm is a six-axis robot plus one external axis: EGM
//! carries axes 1..6 in `joints` and axis 7 in `external_joints` (eax_a), in degrees.

use abbegm::msg::{EgmFeedBack, EgmJoints};

/// Joints of a YuMi arm.
pub const DOF: usize = 7;
/// Where axis 7 sits in our chain order.
const AXIS7_IN_CHAIN: usize = 2;

/// Chain order (radians) to ABB's robot axes 1..6 and external axis a (degrees).
pub fn to_abb(q: &[f64]) -> ([f64; 6], f64) {
    let d = |i: usize| q[i].to_degrees();
    ([d(0), d(1), d(3), d(4), d(5), d(6)], d(AXIS7_IN_CHAIN))
}

/// ABB's axes 1..6 and external axis a (degrees) to chain order (radians).
pub fn from_abb(axes: &[f64; 6], eax_a: f64) -> [f64; DOF] {
    let r = |x: f64| x.to_radians();
    [
        r(axes[0]),
        r(axes[1]),
        r(eax_a),
        r(axes[2]),
        r(axes[3]),
        r(axes[4]),
        r(axes[5]),
    ]
}

/// The two EGM joint vectors of a chain-order pose.
pub fn egm_joints(q: &[f64]) -> (EgmJoints, EgmJoints) {
    let (axes, eax) = to_abb(q);
    (
        EgmJoints {
            joints: axes.to_vec(),
        },
        EgmJoints { joints: vec![eax] },
    )
}

/// A chain-order pose from EGM joint vectors, if they have 6 and at least 1 finite values.
pub fn from_egm(joints: Option<&EgmJoints>, external: Option<&EgmJoints>) -> Option<[f64; DOF]> {
    let j = &joints?.joints;
    let e = external?.joints.first().copied()?;
    if j.len() != 6 || !j.iter().all(|x| x.is_finite()) || !e.is_finite() {
        return None;
    }
    let axes = [j[0], j[1], j[2], j[3], j[4], j[5]];
    Some(from_abb(&axes, e))
}

/// The measured pose of a robot's feedback.
pub fn from_feedback(f: &EgmFeedBack) -> Option<[f64; DOF]> {
    from_egm(f.joints.as_ref(), f.external_joints.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_seven_travels_as_the_external_axis() {
        let q = [0.1, 0.2, 0.7, 0.3, 0.4, 0.5, 0.6];
        let (axes, eax) = to_abb(&q);
        assert!((eax - 0.7f64.to_degrees()).abs() < 1e-12);
        assert!((axes[2] - 0.3f64.to_degrees()).abs() < 1e-12, "ABB axis 3");
        assert!((axes[5] - 0.6f64.to_degrees()).abs() < 1e-12, "ABB axis 6");
        let back = from_abb(&axes, eax);
        for (a, b) in back.iter().zip(q) {
            assert!((a - b).abs() < 1e-12);
        }
        let (j, e) = egm_joints(&q);
        assert_eq!(from_egm(Some(&j), Some(&e)).unwrap().len(), DOF);
        assert!(from_egm(Some(&j), None).is_none());
        let short = EgmJoints {
            joints: vec![0.0; 5],
        };
        assert!(from_egm(Some(&short), Some(&e)).is_none());
    }
}
