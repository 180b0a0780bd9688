//! The 3D replay channels: messages of Foxglove's own schemas (`foxglove.SceneUpdate`,
//! `foxglove.FrameTransforms`) in their JSON form, which Foxglove's 3D panel draws with no set-up
//! or plug-in.
//!
//! - `/tf`: every link's pose in the base frame at every trajectory step;
//! - `/scene/arm`: the arm as entities locked to its link frames (a cylinder per collision
//!   capsule, a sphere per joint, the hand's box, the tip, and the object it holds), sent when an
//!   episode starts and when the hand picks or places: `/tf` moves them;
//! - `/scene/table`: the table, the robot's body, the objects where they lie, the episode's touches,
//!   its goal (for goals that are places on the table) and a label, at the episode's start and
//!   after each primitive.
//!
//! Geometry comes from the arm's own description (its chain, capsules, boxes and body), so another
//! robot's URDF and setup replay with no code of their own. Coordinates are written to five
//! decimals (10 micrometres, [`super::messages::Dec5Formatter`]): far finer than a picture
//! needs, and short.

use common::embodiment::YumiArm;
use common::robot::Frame;
use common::table::TableConfig;
use common::Space;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;
use serde_json::Value;

pub const ARM: &str = "/scene/arm";
pub const TABLE: &str = "/scene/table";
pub const TF: &str = "/tf";

#[derive(Serialize, Clone, Copy)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vec3 {
    fn new(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3 { x, y, z }
    }
    fn of(v: &Vector3<f64>) -> Vec3 {
        Vec3::new(v.x, v.y, v.z)
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Quat {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quat {
    const IDENTITY: Quat = Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
    fn of(q: &UnitQuaternion<f64>) -> Quat {
        Quat {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
    fn of_matrix(m: &Matrix3<f64>) -> Quat {
        Quat::of(&UnitQuaternion::from_rotation_matrix(
            &Rotation3::from_matrix_unchecked(*m),
        ))
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Pose {
    pub position: Vec3,
    pub orientation: Quat,
}

impl Pose {
    fn at(p: Vec3) -> Pose {
        Pose {
            position: p,
            orientation: Quat::IDENTITY,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Color {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

const fn rgba(r: f32, g: f32, b: f32, a: f32) -> Color {
    Color { r, g, b, a }
}

const LINK: Color = rgba(0.78, 0.78, 0.82, 1.0);
const JOINT: Color = rgba(0.35, 0.35, 0.42, 1.0);
const HAND: Color = rgba(0.95, 0.6, 0.2, 1.0);
const TIP: Color = rgba(0.85, 0.1, 0.1, 1.0);
const TABLE_TOP: Color = rgba(0.76, 0.6, 0.42, 1.0);
const BODY: Color = rgba(0.3, 0.3, 0.35, 1.0);
const TOUCH: Color = rgba(0.9, 0.1, 0.1, 1.0);
const GOAL: Color = rgba(1.0, 0.85, 0.0, 0.55);
const LABEL: Color = rgba(0.1, 0.1, 0.1, 1.0);
const OBJECTS: [Color; 2] = [rgba(0.15, 0.35, 0.95, 1.0), rgba(0.15, 0.75, 0.3, 1.0)];

fn object_color(i: usize) -> Color {
    OBJECTS.get(i).copied().unwrap_or(rgba(0.6, 0.2, 0.8, 1.0))
}

#[derive(Serialize)]
pub struct Cube {
    pub pose: Pose,
    pub size: Vec3,
    pub color: Color,
}

#[derive(Serialize)]
pub struct Sphere {
    pub pose: Pose,
    pub size: Vec3,
    pub color: Color,
}

#[derive(Serialize)]
pub struct Cylinder {
    pub pose: Pose,
    pub size: Vec3,
    pub bottom_scale: f32,
    pub top_scale: f32,
    pub color: Color,
}

#[derive(Serialize)]
pub struct Text {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f32,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

/// A `foxglove.SceneEntity`; the primitive kinds it does not use (and its metadata) stay empty
/// arrays, which Foxglove's schema requires and every version of the 3D panel accepts.
#[derive(Serialize)]
pub struct Entity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    pub lifetime: Time,
    pub frame_locked: bool,
    pub metadata: Vec<Value>,
    pub arrows: Vec<Value>,
    pub cubes: Vec<Cube>,
    pub spheres: Vec<Sphere>,
    pub cylinders: Vec<Cylinder>,
    pub lines: Vec<Value>,
    pub triangles: Vec<Value>,
    pub texts: Vec<Text>,
    pub models: Vec<Value>,
}

impl Entity {
    fn new(t: Time, frame: &str, id: &str) -> Entity {
        Entity {
            timestamp: t,
            frame_id: frame.to_string(),
            id: id.to_string(),
            lifetime: Time { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// A `foxglove.SceneUpdate`: entities replace those of the same id on the topic.
#[derive(Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<Value>,
    pub entities: Vec<Entity>,
}

/// A `foxglove.FrameTransform`.
#[derive(Serialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vec3,
    pub rotation: Quat,
}

/// A `foxglove.FrameTransforms`.
#[derive(Serialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

/// What the table scene shows at one moment of an episode.
pub struct TableView<'a> {
    pub objects: &'a [[f64; 2]],
    /// The object the hand holds (drawn with the arm, not on the table).
    pub held: Option<usize>,
    pub touches: &'a [[f64; 2]],
    pub goal: Option<(Space, &'a [f64])>,
    pub label: &'a str,
}

/// The fixed geometry of one arm and its table, from which every 3D message is built.
pub struct Scene {
    base: String,
    links: Vec<String>,
    capsules: Vec<(usize, usize, f64)>,
    boxes: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
    tip: usize,
    body: ([f64; 3], [f64; 3]),
    table: TableConfig,
    frames: Vec<Frame>,
}

fn cylinder_between(a: &Vector3<f64>, b: &Vector3<f64>, radius: f64, color: Color) -> Cylinder {
    let d = b - a;
    let len = d.norm();
    let rot = if len < 1e-9 {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
            // Exactly opposite to z: half a turn about x.
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
    };
    Cylinder {
        pose: Pose {
            position: Vec3::of(&((a + b) / 2.0)),
            orientation: Quat::of(&rot),
        },
        size: Vec3::new(2.0 * radius, 2.0 * radius, len),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

fn disk(x: f64, y: f64, z: f64, radius: f64, color: Color) -> Cylinder {
    Cylinder {
        pose: Pose::at(Vec3::new(x, y, z)),
        size: Vec3::new(2.0 * radius, 2.0 * radius, 0.01),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

fn ball(p: Vec3, diameter: f64, color: Color) -> Sphere {
    Sphere {
        pose: Pose::at(p),
        size: Vec3::new(diameter, diameter, diameter),
        color,
    }
}

impl Scene {
    pub fn new(arm: &YumiArm) -> Scene {
        let spec = arm.spec();
        let chain = arm.chain();
        Scene {
            base: chain.base.clone(),
            links: chain
                .joints()
                .iter()
                .map(|j| j.child_link.clone())
                .collect(),
            capsules: spec
                .capsules
                .iter()
                .map(|c| (c.from, c.to, c.radius as f64))
                .collect(),
            boxes: spec
                .boxes
                .iter()
                .map(|b| {
                    let h = b.cuboid.half_extents;
                    (
                        b.frame,
                        b.offset,
                        Vector3::new(h.x as f64, h.y as f64, h.z as f64),
                    )
                })
                .collect(),
            tip: chain.joints().len().saturating_sub(1),
            body: spec.body,
            table: spec.table.clone(),
            frames: chain.frames_buf(),
        }
    }

    /// The base frame every entity is drawn in.
    pub fn base_frame(&self) -> &str {
        &self.base
    }

    /// Forward kinematics of `q` into the scene's frame buffer.
    pub fn pose(&mut self, arm: &YumiArm, q: &[f64]) {
        arm.chain().link_poses(q, &mut self.frames);
    }

    /// The arm as entities locked to its link frames (so that only `/tf` changes along a
    /// trajectory): per link its capsule as a cylinder towards the next link's origin, a sphere
    /// at its joint, the hand's boxes, the tip, and the object held, if any. Offsets between
    /// frames are taken at the last posed angles; they are constant for capsules that end at the
    /// next movable joint's origin, as the setups' do.
    pub fn arm_update(&self, t_ns: u64, held: Option<usize>) -> SceneUpdate {
        let t = Time::from_ns(t_ns);
        let f = &self.frames;
        let mut entities: Vec<Entity> = Vec::new();
        let entity = |i: usize, entities: &mut Vec<Entity>| -> usize {
            let id = format!("link:{}", self.links[i]);
            if let Some(k) = entities.iter().position(|e| e.id == id) {
                return k;
            }
            let mut e = Entity::new(t, &self.links[i], &id);
            e.frame_locked = true;
            entities.push(e);
            entities.len() - 1
        };
        for &(from, to, r) in &self.capsules {
            let (Some(a), Some(b)) = (f.get(from), f.get(to)) else {
                continue;
            };
            let local = a.rot.transpose() * (b.pos - a.pos);
            let k = entity(from, &mut entities);
            entities[k]
                .cylinders
                .push(cylinder_between(&Vector3::zeros(), &local, r, LINK));
            entities[k]
                .spheres
                .push(ball(Vec3::new(0.0, 0.0, 0.0), 2.0 * r * 1.05, JOINT));
        }
        for (frame, offset, half) in &self.boxes {
            if *frame < f.len() {
                let k = entity(*frame, &mut entities);
                entities[k].cubes.push(Cube {
                    pose: Pose::at(Vec3::of(offset)),
                    size: Vec3::of(&(half * 2.0)),
                    color: HAND,
                });
            }
        }
        if self.tip < f.len() {
            let k = entity(self.tip, &mut entities);
            entities[k]
                .spheres
                .push(ball(Vec3::new(0.0, 0.0, 0.0), 0.02, TIP));
            let mut h = Entity::new(t, &self.links[self.tip], "held");
            h.frame_locked = true;
            if let Some(i) = held {
                // Just below the tip, whatever the hand's orientation: offset in the base
                // frame's -z, expressed in the tip frame.
                let down = f[self.tip].rot.transpose() * Vector3::new(0.0, 0.0, -0.01);
                let mut d = disk(0.0, 0.0, 0.0, self.table.object_radius, object_color(i));
                d.pose.position = Vec3::of(&down);
                d.pose.orientation = Quat::of_matrix(&f[self.tip].rot.transpose());
                h.cylinders.push(d);
            }
            entities.push(h);
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// Every link's pose in the base frame, at the last posed joint angles.
    pub fn transforms(&self, t_ns: u64) -> FrameTransforms {
        let t = Time::from_ns(t_ns);
        FrameTransforms {
            transforms: self
                .links
                .iter()
                .zip(&self.frames)
                .map(|(name, f)| FrameTransform {
                    timestamp: t,
                    parent_frame_id: self.base.clone(),
                    child_frame_id: name.clone(),
                    translation: Vec3::of(&f.pos),
                    rotation: Quat::of_matrix(&f.rot),
                })
                .collect(),
        }
    }

    /// The table, the robot's body, the objects, the touches, the goal and the label.
    pub fn table_update(&self, t_ns: u64, view: &TableView) -> SceneUpdate {
        let t = Time::from_ns(t_ns);
        let tb = &self.table;
        let z = tb.z;
        let mut table = Entity::new(t, &self.base, "table");
        table.cubes.push(Cube {
            pose: Pose::at(Vec3::new(
                (tb.x[0] + tb.x[1]) / 2.0,
                (tb.y[0] + tb.y[1]) / 2.0,
                z - tb.thickness / 2.0,
            )),
            size: Vec3::new(tb.x[1] - tb.x[0], tb.y[1] - tb.y[0], tb.thickness),
            color: TABLE_TOP,
        });
        let (lo, hi) = self.body;
        table.cubes.push(Cube {
            pose: Pose::at(Vec3::new(
                (lo[0] + hi[0]) / 2.0,
                (lo[1] + hi[1]) / 2.0,
                (lo[2] + hi[2]) / 2.0,
            )),
            size: Vec3::new(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]),
            color: BODY,
        });
        let mut objects = Entity::new(t, &self.base, "objects");
        for (i, o) in view.objects.iter().enumerate() {
            if view.held != Some(i) {
                objects.cylinders.push(disk(
                    o[0],
                    o[1],
                    z + 0.005,
                    tb.object_radius,
                    object_color(i),
                ));
            }
        }
        let mut touches = Entity::new(t, &self.base, "touches");
        for p in view.touches {
            touches
                .spheres
                .push(ball(Vec3::new(p[0], p[1], z + 0.01), 0.02, TOUCH));
        }
        let mut goal = Entity::new(t, &self.base, "goal");
        if let Some((space, g)) = view.goal {
            // Goals that are places on the table: a touch, an object's place, both objects'.
            let places: Vec<[f64; 2]> = match space {
                Space::Omega0 | Space::Omega1 | Space::Omega2 if g.len() >= 2 => vec![[g[0], g[1]]],
                Space::Omega3 if g.len() >= 4 => vec![[g[0], g[1]], [g[2], g[3]]],
                _ => Vec::new(),
            };
            for p in places {
                goal.cylinders
                    .push(disk(p[0], p[1], z + 0.002, tb.object_radius * 0.6, GOAL));
            }
        }
        let mut label = Entity::new(t, &self.base, "label");
        label.texts.push(Text {
            pose: Pose::at(Vec3::new(
                (tb.x[0] + tb.x[1]) / 2.0,
                (tb.y[0] + tb.y[1]) / 2.0,
                z + 0.45,
            )),
            billboard: true,
            font_size: 16.0,
            scale_invariant: true,
            color: LABEL,
            text: view.label.to_string(),
        });
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![table, objects, touches, goal, label],
        }
    }
}

/// Foxglove's published JSON schemas of the 3D channels, embedded as they are published (the
/// npm package @foxglove/schemas 2.1.0, MIT; foxglove/README.md says how they were taken): the 3D
/// panel recognises the messages by these names, and the viewer's parser reads these schemas
/// whole. tests/viewer checks that the record holds exactly them.
const SCENE_UPDATE: &str = include_str!("foxglove/SceneUpdate.json");
const FRAME_TRANSFORMS: &str = include_str!("foxglove/FrameTransforms.json");

/// The jsonschema of each 3D channel, by topic: (schema name, schema text).
pub fn schema(topic: &str) -> Option<(&'static str, &'static str)> {
    match topic {
        ARM | TABLE => Some(("foxglove.SceneUpdate", SCENE_UPDATE)),
        TF => Some(("foxglove.FrameTransforms", FRAME_TRANSFORMS)),
        _ => None,
    }
}
