//! A YuMi arm (or any serial arm described by a URDF) driven by one DMP per joint.
//!
//! The tip link's path crossing the table top inside its rectangle is the touch: the arm stops at
//! its last pose above the table and the primitive ends. Any collision shape of the arm (capsules
//! between consecutive link origins, boxes for the hand) entering the table, the robot's body or the
//! floor is a collision. The narrow phase uses parry (rapier3d's geometry) after an AABB cull.

use super::{Embodiment, PrimitiveEnd, Trajectory};
use crate::dmp::{Dmp, DmpIntegrator, DmpParams};
use crate::robot::kinematics::advance_sin_cos;
use crate::robot::{Chain, Frame, JointLimits};
use crate::table::TableConfig;
use nalgebra::Vector3;
use rand::RngCore;
use rapier3d::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d::parry::math::{Pose, Rot3, Vector};
use rapier3d::parry::query::details::{
    intersection_test_aabb_segment, intersection_test_cuboid_cuboid,
};
use rapier3d::parry::query::intersection_test;
use rapier3d::parry::shape::{Capsule, Cuboid, Segment};

/// A capsule from the origin of link frame `from` to the origin of frame `to` (indices into the
/// chain's joints).
#[derive(Debug, Clone)]
pub struct CapsuleShape {
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub radius: f32,
    /// Whether it is tested against the robot's own body (not for links mounted on it).
    pub against_body: bool,
}

/// A box attached to link frame `frame`, centred at `offset` in it.
#[derive(Debug, Clone)]
pub struct BoxShape {
    pub name: String,
    pub frame: usize,
    /// The box's centre in the link frame (its axes are the link's).
    pub offset: Vector3<f64>,
    pub cuboid: Cuboid,
    pub against_body: bool,
}

/// A fixed axis-aligned obstacle in the body frame.
#[derive(Debug, Clone)]
struct Obstacle {
    pose: Pose,
    cuboid: Cuboid,
    aabb: Aabb,
}

impl Obstacle {
    fn from_bounds(min: [f64; 3], max: [f64; 3]) -> Self {
        let c = Vector::new(
            ((min[0] + max[0]) / 2.0) as f32,
            ((min[1] + max[1]) / 2.0) as f32,
            ((min[2] + max[2]) / 2.0) as f32,
        );
        let h = Vector::new(
            ((max[0] - min[0]) / 2.0) as f32,
            ((max[1] - min[1]) / 2.0) as f32,
            ((max[2] - min[2]) / 2.0) as f32,
        );
        let pose = Pose::from_translation(c);
        let cuboid = Cuboid::new(h);
        Obstacle {
            aabb: cuboid.aabb(&pose),
            pose,
            cuboid,
        }
    }
}

/// How normalised parameters map to DMP goals and weights. Parameters per joint j are
/// (w_j, g_j), as in the paper's theta = (a_1, ..., a_7), a_j = (w_j, g_j).
#[derive(Debug, Clone)]
pub struct ParamMap {
    pub goal_low: Vec<f64>,
    pub goal_high: Vec<f64>,
    pub weight_max: f64,
}

impl ParamMap {
    pub fn goal(&self, j: usize, p: f64) -> f64 {
        self.goal_low[j] + (p + 1.0) / 2.0 * (self.goal_high[j] - self.goal_low[j])
    }

    /// The normalised parameter that gives goal angle `g` for joint j (clamped to [-1, 1]).
    pub fn goal_param(&self, j: usize, g: f64) -> f64 {
        (2.0 * (g - self.goal_low[j]) / (self.goal_high[j] - self.goal_low[j]) - 1.0)
            .clamp(-1.0, 1.0)
    }

    pub fn weight(&self, p: f64) -> f64 {
        p * self.weight_max
    }
}

/// Everything needed to build a [`YumiArm`]; validated by the setup loader.
#[derive(Debug, Clone)]
pub struct YumiSpec {
    pub chain: Chain,
    pub start: Vec<f64>,
    pub params: ParamMap,
    pub dmp: DmpParams,
    pub capsules: Vec<CapsuleShape>,
    pub boxes: Vec<BoxShape>,
    pub body: ([f64; 3], [f64; 3]),
    pub floor_z: f64,
    pub table: TableConfig,
}

#[derive(Debug, Clone)]
pub struct YumiArm {
    spec: YumiSpec,
    limits: Vec<JointLimits>,
    tip: usize,
    table: Obstacle,
    body: Obstacle,
    floor: Obstacle,
}

/// The outcome of testing one pose for collisions.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub shape: String,
    pub obstacle: &'static str,
}

fn to_pose(frame: &Frame) -> Pose {
    let iso = frame.to_isometry();
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

impl YumiArm {
    pub fn new(spec: YumiSpec) -> Self {
        let t = &spec.table;
        let table =
            Obstacle::from_bounds([t.x[0], t.y[0], t.z - t.thickness], [t.x[1], t.y[1], t.z]);
        let body = Obstacle::from_bounds(spec.body.0, spec.body.1);
        let floor = Obstacle::from_bounds(
            [-10.0, -10.0, spec.floor_z - 1.0],
            [10.0, 10.0, spec.floor_z],
        );
        YumiArm {
            limits: spec.chain.limits(),
            tip: spec.chain.joints().len() - 1,
            table,
            body,
            floor,
            spec,
        }
    }

    pub fn chain(&self) -> &Chain {
        &self.spec.chain
    }

    pub fn spec(&self) -> &YumiSpec {
        &self.spec
    }

    pub fn param_map(&self) -> &ParamMap {
        &self.spec.params
    }

    pub fn table(&self) -> &TableConfig {
        &self.spec.table
    }

    /// The first collision of the arm at joint angles `q`, if any.
    pub fn collision_at(&self, q: &[f64]) -> Option<Contact> {
        let mut frames = self.spec.chain.frames_buf();
        self.spec.chain.link_poses(q, &mut frames);
        self.first_contact(&frames)
    }

    fn obstacles(&self, against_body: bool) -> impl Iterator<Item = (&'static str, &Obstacle)> {
        [("table", &self.table), ("floor", &self.floor)]
            .into_iter()
            .chain(against_body.then_some(("body", &self.body)))
    }

    /// Three tests per shape and obstacle, cheapest first: AABBs; the capsule's segment against the
    /// obstacle grown by its radius (a superset of the exact test); then parry's exact test.
    fn first_contact(&self, frames: &[Frame]) -> Option<Contact> {
        let id = Pose::IDENTITY;
        // Shapes wholly above the table top and in front of the body meet nothing: most of them,
        // most of the time. Checked in f64 before any parry shape is built.
        let clear_z = self.spec.table.z.max(self.spec.floor_z);
        let body_front = self.spec.body.1[0];
        let clear = |lowest: f64, rearmost: f64, against_body: bool| {
            lowest > clear_z && (!against_body || rearmost > body_front)
        };
        for c in &self.spec.capsules {
            let (pa, pb) = (&frames[c.from].pos, &frames[c.to].pos);
            let r = c.radius as f64;
            if clear(pa.z.min(pb.z) - r, pa.x.min(pb.x) - r, c.against_body) {
                continue;
            }
            let a = to_vec(pa);
            let b = to_vec(pb);
            let aabb = Aabb::new(a.min(b), a.max(b)).loosened(c.radius);
            for (name, o) in self.obstacles(c.against_body) {
                if aabb.intersects(&o.aabb)
                    && intersection_test_aabb_segment(
                        &o.aabb.loosened(c.radius),
                        &Segment::new(a, b),
                    )
                    && intersection_test(&id, &Capsule::new(a, b, c.radius), &o.pose, &o.cuboid)
                        .map_or(true, |i| i.intersecting)
                {
                    return Some(Contact {
                        shape: c.name.clone(),
                        obstacle: name,
                    });
                }
            }
        }
        for bx in &self.spec.boxes {
            // The box's AABB from its rotation (|R| h), so that the parry pose is only built
            // when the narrow phase runs.
            let f = &frames[bx.frame];
            let centre = f.point(&bx.offset);
            let h = Vector3::new(
                bx.cuboid.half_extents.x as f64,
                bx.cuboid.half_extents.y as f64,
                bx.cuboid.half_extents.z as f64,
            );
            let ext = f.rot.abs() * h;
            if clear(centre.z - ext.z, centre.x - ext.x, bx.against_body) {
                continue;
            }
            let aabb = Aabb::new(to_vec(&(centre - ext)), to_vec(&(centre + ext)));
            for (name, o) in self.obstacles(bx.against_body) {
                if aabb.intersects(&o.aabb) {
                    let pose = to_pose(&Frame {
                        rot: f.rot,
                        pos: centre,
                    });
                    if intersection_test_cuboid_cuboid(
                        &o.pose.inv_mul(&pose),
                        &o.cuboid,
                        &bx.cuboid,
                    ) {
                        return Some(Contact {
                            shape: bx.name.clone(),
                            obstacle: name,
                        });
                    }
                }
            }
        }
        let tip = frames[self.tip].pos;
        let t = &self.spec.table;
        let in_table = tip.z < t.z && tip.z > t.z - t.thickness && t.contains([tip.x, tip.y]);
        if in_table || tip.z < self.spec.floor_z {
            return Some(Contact {
                shape: "tip".into(),
                obstacle: if in_table { "table" } else { "floor" },
            });
        }
        None
    }

    /// The tip's position at joint angles `q`.
    pub fn tip_position(&self, q: &[f64]) -> [f64; 3] {
        let p = self.spec.chain.tip_position(q);
        [p.x, p.y, p.z]
    }
}

impl Embodiment for YumiArm {
    fn primitive_dim(&self) -> usize {
        2 * self.spec.chain.dof()
    }

    fn start_state(&self) -> Vec<f64> {
        self.spec.start.clone()
    }

    fn run_primitive(
        &self,
        state: &mut [f64],
        primitive: &[f64],
        _rng: &mut dyn RngCore,
        mut trace: Option<&mut Trajectory>,
    ) -> PrimitiveEnd {
        let map = &self.spec.params;
        let mut dmps: Vec<Dmp> = state
            .iter()
            .enumerate()
            .map(|(j, &x0)| {
                Dmp::new(
                    x0,
                    map.goal(j, primitive[2 * j + 1]),
                    map.weight(primitive[2 * j]),
                )
            })
            .collect();
        let mut integ = DmpIntegrator::new(self.spec.dmp);
        let mut frames = self.spec.chain.frames_buf();
        let mut q = state.to_vec();
        let mut prev_q = q.clone();
        let mut sc: Vec<(f64, f64)> = q.iter().map(|a| a.sin_cos()).collect();
        self.spec.chain.link_poses_trig(&q, &sc, &mut frames);
        let mut prev_tip = frames[self.tip].pos;
        let table = &self.spec.table;
        for _ in 0..self.spec.dmp.steps() {
            prev_q.copy_from_slice(&q);
            integ.step(&mut dmps);
            for (((d, qj), lim), t) in dmps
                .iter_mut()
                .zip(q.iter_mut())
                .zip(&self.limits)
                .zip(sc.iter_mut())
            {
                if d.x < lim.lower || d.x > lim.upper {
                    d.x = d.x.clamp(lim.lower, lim.upper);
                    d.v = 0.0;
                }
                *t = advance_sin_cos(*t, d.x, d.x - *qj);
                *qj = d.x;
            }
            if let Some(t) = trace.as_deref_mut() {
                t.push(q.clone());
            }
            self.spec.chain.link_poses_trig(&q, &sc, &mut frames);
            let tip = frames[self.tip].pos;
            if let Some(p) =
                table.crossing([prev_tip.x, prev_tip.y, prev_tip.z], [tip.x, tip.y, tip.z])
            {
                if self.first_contact_except_tip(&frames) {
                    state.copy_from_slice(&q);
                    return PrimitiveEnd::Collision;
                }
                // The table stops the arm at its last pose above the top.
                state.copy_from_slice(&prev_q);
                return PrimitiveEnd::Touch(p);
            }
            if self.first_contact(&frames).is_some() {
                state.copy_from_slice(&q);
                return PrimitiveEnd::Collision;
            }
            prev_tip = tip;
        }
        state.copy_from_slice(&q);
        PrimitiveEnd::Air
    }

    fn as_yumi(&self) -> Option<&YumiArm> {
        Some(self)
    }
}

impl YumiArm {
    /// Collision of any shape but the tip point (which is touching the table).
    fn first_contact_except_tip(&self, frames: &[Frame]) -> bool {
        matches!(self.first_contact(frames), Some(c) if c.shape != "tip")
    }
}
