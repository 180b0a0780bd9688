//! A YuMi arm (or any serial arm described by a URDF) driven by one DMP per joint.
//!
//! The tip link's path crossing the table top inside its rectangle is the touch: the arm stops at
//! its last pose above the table and the primitive ends. Any collision shape of the arm (capsules
//! between consecutive link origins, boxes for the hand) entering the table, the robot's body or the
//! floor is a collision. The narrow phase uses parry (rapier3d's geometry) after an AABB cull.

use super::{Embodiment, PrimitiveEnd, Trajectory};
use crate::dmp::{to_lanes, DmpParams, Dmps, Lane, LANES};
use crate::robot::kinematics::advance_sin_cos;
use crate::robot::{Chain, Frame};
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

/// Metres added to a pose's movement bound before comparing it with its clearance: above the
/// f32 rounding of the shapes parry tests (a micrometre at a metre from the base).
const CLEARANCE_MARGIN: f64 = 1e-6;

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
    /// Its bounds in f64, for the clearance of a pose.
    min: [f64; 3],
    max: [f64; 3],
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
            min,
            max,
        }
    }

    /// A lower bound of the distance from this obstacle to anything within the box
    /// [lo, hi] (the largest gap between the two along an axis); zero or less if they meet.
    fn gap(&self, lo: &Vector3<f64>, hi: &Vector3<f64>) -> f64 {
        let mut g = f64::NEG_INFINITY;
        for a in 0..3 {
            let below = self.min[a] - hi[a];
            let above = lo[a] - self.max[a];
            let d = if below > above { below } else { above };
            if d > g {
                g = d;
            }
        }
        g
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
    /// Per movable joint, how far from its pivot any point the contact tests look at can be
    /// (the lengths of the links after it, plus a box's own reach): turning the joint by d moves
    /// no such point more than d times this. In lanes, as the primitive's joints.
    reach: Vec<Lane>,
    /// Each movable joint's range (lower, upper).
    range: Vec<(f64, f64)>,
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

/// [`YumiArm::reach`]: for each movable joint, the largest distance from its pivot (its link
/// frame's origin) to a link origin after it, along the chain (a bound whatever the other
/// joints), plus the reach of a box carried by that link from the link's origin.
fn reach(spec: &YumiSpec) -> Vec<f64> {
    let joints = spec.chain.joints();
    let mut extra = vec![0.0f64; joints.len()];
    for b in &spec.boxes {
        let h = &b.cuboid.half_extents;
        let half = Vector3::new(h.x as f64, h.y as f64, h.z as f64);
        extra[b.frame] = extra[b.frame].max(b.offset.norm() + half.norm());
    }
    spec.chain
        .movable_axes()
        .iter()
        .map(|&(k, _)| {
            let mut along = 0.0f64;
            let mut far = extra[k];
            for (i, j) in joints.iter().enumerate().skip(k + 1) {
                along += j.origin.translation.vector.norm();
                far = far.max(along + extra[i]);
            }
            far
        })
        .collect()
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
            range: spec
                .chain
                .limits()
                .iter()
                .map(|l| (l.lower, l.upper))
                .collect(),
            reach: to_lanes(reach(&spec), spec.chain.dof(), 0.0),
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
        self.contacts::<false>(frames).0
    }

    /// [`YumiArm::first_contact`], and with `CLEARANCE` a lower bound of how far every shape
    /// and the tip are from what it could find (0 when something may be near): while no point
    /// has moved that far, it would find nothing. A shape wholly above the table top and in
    /// front of the body is that far from all three obstacles; another, its AABB's gap to each.
    #[inline(always)]
    fn contacts<const CLEARANCE: bool>(&self, frames: &[Frame]) -> (Option<Contact>, f64) {
        let id = Pose::IDENTITY;
        // Shapes wholly above the table top and in front of the body meet nothing: most of them,
        // most of the time. Checked in f64 before any parry shape is built.
        let clear_z = self.spec.table.z.max(self.spec.floor_z);
        let body_front = self.spec.body.1[0];
        let clear = |lowest: f64, rearmost: f64, against_body: bool| {
            lowest > clear_z && (!against_body || rearmost > body_front)
        };
        let mut least = f64::INFINITY;
        // A clear shape's clearance: how far above the table top and the floor, and in front
        // of the body.
        let margin = |least: &mut f64, lowest: f64, rearmost: f64, against_body: bool| {
            let mut m = lowest - clear_z;
            if against_body && rearmost - body_front < m {
                m = rearmost - body_front;
            }
            if m < *least {
                *least = m;
            }
        };
        // Another's: its AABB's gap to each obstacle.
        let gaps = |least: &mut f64, lo: &Vector3<f64>, hi: &Vector3<f64>, against_body: bool| {
            if *least > 0.0 {
                for (_, o) in self.obstacles(against_body) {
                    let g = o.gap(lo, hi);
                    if g < *least {
                        *least = g;
                    }
                }
            }
        };
        for c in &self.spec.capsules {
            let (pa, pb) = (&frames[c.from].pos, &frames[c.to].pos);
            let r = c.radius as f64;
            let (lowest, rearmost) = (pa.z.min(pb.z) - r, pa.x.min(pb.x) - r);
            if clear(lowest, rearmost, c.against_body) {
                if CLEARANCE {
                    margin(&mut least, lowest, rearmost, c.against_body);
                }
                continue;
            }
            if CLEARANCE {
                let rv = Vector3::repeat(r);
                gaps(
                    &mut least,
                    &(pa.inf(pb) - rv),
                    &(pa.sup(pb) + rv),
                    c.against_body,
                );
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
                    let contact = Contact {
                        shape: c.name.clone(),
                        obstacle: name,
                    };
                    return (Some(contact), 0.0);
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
            let (lowest, rearmost) = (centre.z - ext.z, centre.x - ext.x);
            if clear(lowest, rearmost, bx.against_body) {
                if CLEARANCE {
                    margin(&mut least, lowest, rearmost, bx.against_body);
                }
                continue;
            }
            if CLEARANCE {
                gaps(
                    &mut least,
                    &(centre - ext),
                    &(centre + ext),
                    bx.against_body,
                );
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
                        let contact = Contact {
                            shape: bx.name.clone(),
                            obstacle: name,
                        };
                        return (Some(contact), 0.0);
                    }
                }
            }
        }
        let tip = frames[self.tip].pos;
        let t = &self.spec.table;
        let in_table = tip.z < t.z && tip.z > t.z - t.thickness && t.contains([tip.x, tip.y]);
        if in_table || tip.z < self.spec.floor_z {
            let contact = Contact {
                shape: "tip".into(),
                obstacle: if in_table { "table" } else { "floor" },
            };
            return (Some(contact), 0.0);
        }
        if CLEARANCE {
            // The tip meets the table only coming down through its top inside the rectangle
            // (a crossing, or inside the slab), the floor only below it.
            let outside = (t.x[0] - tip.x)
                .max(tip.x - t.x[1])
                .max(t.y[0] - tip.y)
                .max(tip.y - t.y[1]);
            let table = (tip.z - t.z).max(outside);
            least = least.min(table).min(tip.z - self.spec.floor_z);
        }
        (None, least)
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
        trace: Option<&mut Trajectory>,
    ) -> PrimitiveEnd {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above), the one requirement of the function.
            return unsafe { self.primitive_avx2(state, primitive, trace, true) };
        }
        self.primitive(state, primitive, trace, true)
    }

    fn as_yumi(&self) -> Option<&YumiArm> {
        Some(self)
    }
}

impl YumiArm {
    /// [`YumiArm::primitive`] compiled for AVX2, where a lane of four joints is one register
    /// (the portable build takes two): about a fifth faster (`cargo bench -p common --bench
    /// primitive`). Rust never fuses or reorders floating-point operations (and AVX2 brings no
    /// fused multiply-add), the sines and cosines are the same library calls, so every result
    /// is the portable build's, rounded the same (the test below).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn primitive_avx2(
        &self,
        state: &mut [f64],
        primitive: &[f64],
        trace: Option<&mut Trajectory>,
        skip_clear: bool,
    ) -> PrimitiveEnd {
        self.primitive(state, primitive, trace, skip_clear)
    }

    /// [`Embodiment::run_primitive`]; with `skip_clear`, the poses that cannot be near any
    /// contact are not computed (the same ends, states and traces: the test below).
    #[inline(always)]
    fn primitive(
        &self,
        state: &mut [f64],
        primitive: &[f64],
        mut trace: Option<&mut Trajectory>,
        skip_clear: bool,
    ) -> PrimitiveEnd {
        let map = &self.spec.params;
        let dof = state.len();
        let goals: Vec<f64> = (0..dof)
            .map(|j| map.goal(j, primitive[2 * j + 1]))
            .collect();
        let weights: Vec<f64> = (0..dof).map(|j| map.weight(primitive[2 * j])).collect();
        let mut dmps = Dmps::new(&self.spec.dmp, state, &goals, &weights, &self.range);
        let mut frames = self.spec.chain.frames_buf();
        // The joints' sines and cosines, now and the step before, in lanes as the DMPs.
        let mut sin = to_lanes(state.iter().map(|a| a.sin()), dof, 0.0);
        let mut cos = to_lanes(state.iter().map(|a| a.cos()), dof, 1.0);
        let (mut prev_sin, mut prev_cos) = (sin.clone(), cos.clone());
        let fk = |q: &[f64], sin: &[Lane], cos: &[Lane], frames: &mut [Frame]| {
            let (s, c) = (sin.as_flattened(), cos.as_flattened());
            self.spec.chain.link_poses_trig(q, s, c, frames);
        };
        fk(dmps.position(), &sin, &cos, &mut frames);
        let mut prev_tip = frames[self.tip].pos;
        let table = &self.spec.table;
        // The last pose whose frames were computed, and how far its shapes were from any
        // contact: while the joints have not turned enough since to move a point that far
        // ([`YumiArm::reach`]), every test below would pass, and the pose is not computed.
        let mut anchor = dmps.lanes().to_vec();
        let mut clearance = self.contacts::<true>(&frames).1;
        let mut skipped = false;
        for _ in 0..self.spec.dmp.steps() {
            dmps.step();
            let (x, px) = (dmps.lanes(), dmps.prev_lanes());
            let mut moved = [0.0; LANES];
            for i in 0..x.len() {
                prev_sin[i] = sin[i];
                prev_cos[i] = cos[i];
                advance_sin_cos(&mut sin[i], &mut cos[i], &x[i], &px[i]);
                for l in 0..LANES {
                    moved[l] += (x[i][l] - anchor[i][l]).abs() * self.reach[i][l];
                }
            }
            let q = dmps.position();
            if let Some(t) = trace.as_deref_mut() {
                t.push(q.to_vec());
            }
            let moved: f64 = moved.iter().sum();
            // A margin far above the rounding of either side.
            if skip_clear && moved + CLEARANCE_MARGIN < clearance {
                skipped = true;
                continue;
            }
            fk(q, &sin, &cos, &mut frames);
            let tip = frames[self.tip].pos;
            if skipped && tip.z < table.z {
                // A crossing's point needs the tip of the step before, not computed then.
                fk(dmps.prev_position(), &prev_sin, &prev_cos, &mut frames);
                prev_tip = frames[self.tip].pos;
                fk(q, &sin, &cos, &mut frames);
            }
            skipped = false;
            if let Some(p) =
                table.crossing([prev_tip.x, prev_tip.y, prev_tip.z], [tip.x, tip.y, tip.z])
            {
                if self.first_contact_except_tip(&frames) {
                    state.copy_from_slice(q);
                    return PrimitiveEnd::Collision;
                }
                // The table stops the arm at its last pose above the top.
                state.copy_from_slice(dmps.prev_position());
                return PrimitiveEnd::Touch(p);
            }
            let (contact, c) = self.contacts::<true>(&frames);
            if contact.is_some() {
                state.copy_from_slice(q);
                return PrimitiveEnd::Collision;
            }
            anchor.copy_from_slice(x);
            clearance = c;
            prev_tip = tip;
        }
        state.copy_from_slice(dmps.position());
        PrimitiveEnd::Air
    }

    /// Collision of any shape but the tip point (which is touching the table).
    fn first_contact_except_tip(&self, frames: &[Frame]) -> bool {
        matches!(self.first_contact(frames), Some(c) if c.shape != "tip")
    }
}

#[cfg(test)]
mod tests {
    use super::{PrimitiveEnd, Trajectory, YumiArm};
    use crate::Setup;
    use rand::Rng;
    use std::path::Path;

    /// A primitive run one way: from `state` (left where it ends), recording its trajectory.
    type Run<'a> = &'a dyn Fn(&YumiArm, &mut [f64], &[f64], &mut Trajectory) -> PrimitiveEnd;

    /// Runs 1,500 random primitives of each arm both ways, each from the state the last one
    /// ended in (the start pose every fourth), and checks that they end the same way, in the
    /// same final state and along the same trajectory, bit for bit; every kind of end occurs.
    fn same_on_random_primitives(seed: u64, one: Run, other: Run) {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/setups");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for name in ["simulation", "left-arm"] {
            let setup = Setup::load(&configs.join(format!("{name}.toml"))).unwrap();
            let arm = setup.world().embodiment().as_yumi().unwrap();
            let mut rng = crate::seeded_rng(seed);
            let mut state = arm.spec.start.clone();
            let mut ends = [0usize; 3];
            for i in 0..1500 {
                if i % 4 == 0 {
                    state.clone_from(&arm.spec.start);
                }
                let prim: Vec<f64> = (0..2 * state.len())
                    .map(|_| rng.random_range(-1.0..=1.0))
                    .collect();
                let (mut a, mut b) = (state.clone(), state.clone());
                let (mut ta, mut tb) = (Vec::new(), Vec::new());
                let ea = one(arm, &mut a, &prim, &mut ta);
                let eb = other(arm, &mut b, &prim, &mut tb);
                assert_eq!(ea, eb, "{name}, primitive {i}");
                if let (PrimitiveEnd::Touch(pa), PrimitiveEnd::Touch(pb)) = (&ea, &eb) {
                    assert_eq!(bits(pa), bits(pb), "{name}, primitive {i}");
                }
                assert_eq!(bits(&a), bits(&b), "{name}, primitive {i}");
                assert_eq!(ta.len(), tb.len(), "{name}, primitive {i}");
                for (p, q) in ta.iter().zip(&tb) {
                    assert_eq!(bits(p), bits(q), "{name}, primitive {i}");
                }
                ends[match ea {
                    PrimitiveEnd::Touch(_) => 0,
                    PrimitiveEnd::Air => 1,
                    PrimitiveEnd::Collision => 2,
                }] += 1;
                state = a;
            }
            assert!(
                ends.iter().all(|&n| n > 50),
                "{name}: every kind of end, {ends:?}"
            );
        }
    }

    /// The AVX2 build of a primitive computes what the portable one does, bit for bit. Where
    /// there are not two builds to compare it says so and checks nothing: on a CPU without
    /// AVX2 the AVX2 build never runs, and with everything compiled for AVX2 the two are one.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_build_is_the_portable_one() {
        let why = if !std::arch::is_x86_feature_detected!("avx2") {
            Some("this CPU has no AVX2: a primitive runs its portable build only")
        } else if cfg!(target_feature = "avx2") {
            Some("the portable build is compiled for AVX2 too (RUSTFLAGS)")
        } else {
            None
        };
        if let Some(why) = why {
            eprintln!("SKIPPED: {why}");
            return;
        }
        same_on_random_primitives(
            7,
            // SAFETY: the CPU has AVX2 (checked above).
            &|arm, s, p, t| unsafe { arm.primitive_avx2(s, p, Some(t), true) },
            &|arm, s, p, t| arm.primitive(s, p, Some(t), true),
        );
    }

    /// Skipping the poses far from any contact changes nothing: the same ends, final states and
    /// trajectories as computing every pose.
    #[test]
    fn skipping_clear_poses_changes_no_primitive() {
        same_on_random_primitives(
            5,
            &|arm, s, p, t| arm.primitive(s, p, Some(t), true),
            &|arm, s, p, t| arm.primitive(s, p, Some(t), false),
        );
    }
}
