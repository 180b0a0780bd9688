//! Reads a URDF with urdf-rs and extracts the serial chain between two links.

use super::kinematics::{Chain, ChainJoint, JointKind, JointLimits};
use crate::error::ConfigError;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A parsed robot description: its links and joints, indexed by name.
#[derive(Debug, Clone)]
pub struct RobotModel {
    file: PathBuf,
    robot: urdf_rs::Robot,
    /// child link name -> index of the joint whose child it is.
    parent_joint: HashMap<String, usize>,
}

impl RobotModel {
    /// Loads a URDF file of at most [`crate::config::MAX_URDF_BYTES`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::config::read_text_limited(path, crate::config::MAX_URDF_BYTES).map_err(
            |source| ConfigError::Read {
                file: path.to_path_buf(),
                source,
            },
        )?;
        Self::parse(path, &text)
    }

    /// Parses URDF text; `path` names it in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Self, ConfigError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| ConfigError::Urdf {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut parent_joint = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            if let Some(prev) = parent_joint.insert(j.child.link.clone(), i) {
                return Err(ConfigError::Urdf {
                    file: path.to_path_buf(),
                    message: format!(
                        "link `{}` is the child of two joints (`{}` and `{}`): the description is not a tree",
                        j.child.link, robot.joints[prev].name, j.name
                    ),
                });
            }
        }
        let links: std::collections::HashSet<&str> =
            robot.links.iter().map(|l| l.name.as_str()).collect();
        for j in &robot.joints {
            for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !links.contains(link.as_str()) {
                    return Err(ConfigError::Urdf {
                        file: path.to_path_buf(),
                        message: format!(
                            "joint `{}` names {role} link `{link}`, which is not defined",
                            j.name
                        ),
                    });
                }
            }
        }
        Ok(RobotModel {
            file: path.to_path_buf(),
            robot,
            parent_joint,
        })
    }

    pub fn file(&self) -> &Path {
        &self.file
    }

    pub fn has_link(&self, name: &str) -> bool {
        self.robot.links.iter().any(|l| l.name == name)
    }

    fn err(&self, message: String) -> ConfigError {
        ConfigError::Urdf {
            file: self.file.clone(),
            message,
        }
    }

    /// The serial chain from `base` to `tip`: every joint on the way, in order from the base.
    /// Revolute and continuous joints are the chain's degrees of freedom; fixed joints are constant.
    pub fn chain(&self, base: &str, tip: &str) -> Result<Chain, ConfigError> {
        for link in [base, tip] {
            if !self.has_link(link) {
                return Err(self.err(format!("link `{link}` is not defined")));
            }
        }
        let mut joints_rev = Vec::new();
        let mut link = tip.to_string();
        while link != base {
            let Some(&ji) = self.parent_joint.get(&link) else {
                return Err(self.err(format!(
                    "no serial chain from `{base}` to `{tip}`: `{link}` has no parent joint and `{base}` is not its ancestor"
                )));
            };
            if joints_rev.len() > self.robot.joints.len() {
                return Err(self.err(format!("the joints above `{tip}` form a cycle")));
            }
            joints_rev.push(ji);
            link = self.robot.joints[ji].parent.link.clone();
        }
        joints_rev.reverse();
        let mut joints = Vec::with_capacity(joints_rev.len());
        for ji in joints_rev {
            let j = &self.robot.joints[ji];
            let [x, y, z] = j.origin.xyz.0;
            let [r, p, yaw] = j.origin.rpy.0;
            let origin = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(r, p, yaw),
            );
            if !(x.is_finite()
                && y.is_finite()
                && z.is_finite()
                && r.is_finite()
                && p.is_finite()
                && yaw.is_finite())
            {
                return Err(self.err(format!("joint `{}`: origin is not finite", j.name)));
            }
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let a = Vector3::from(j.axis.xyz.0);
                    if !(a.norm() > 1e-9) || !a.iter().all(|v| v.is_finite()) {
                        return Err(self.err(format!("joint `{}`: axis {:?} is not a direction", j.name, j.axis.xyz.0)));
                    }
                    let limits = if matches!(j.joint_type, urdf_rs::JointType::Continuous) {
                        JointLimits {
                            lower: -std::f64::consts::PI,
                            upper: std::f64::consts::PI,
                            velocity: j.limit.velocity,
                        }
                    } else {
                        if !(j.limit.lower < j.limit.upper) {
                            return Err(self.err(format!(
                                "joint `{}`: revolute joint needs <limit> with lower < upper (got {} .. {})",
                                j.name, j.limit.lower, j.limit.upper
                            )));
                        }
                        JointLimits {
                            lower: j.limit.lower,
                            upper: j.limit.upper,
                            velocity: j.limit.velocity,
                        }
                    };
                    JointKind::Revolute {
                        axis: Unit::new_normalize(a),
                        limits,
                    }
                }
                ref other => {
                    return Err(self.err(format!(
                        "joint `{}`: type {other:?} is not supported (revolute, continuous and fixed are)",
                        j.name
                    )))
                }
            };
            joints.push(ChainJoint {
                name: j.name.clone(),
                child_link: j.child.link.clone(),
                origin,
                kind,
            });
        }
        Ok(Chain::new(base.to_string(), tip.to_string(), joints))
    }
}
