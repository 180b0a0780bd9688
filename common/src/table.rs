//! The interactive table, independent of any robot (docs/design.md#table-objects-and-sounds; paper, section 4.1).
//!
//! Touches on the table pick and place two virtual disks, blue (object 1) and green (object 2). A
//! touch within R of an object's centre picks it; the next touch places it there. Touching the
//! other object while holding one, or placing where the disks would overlap, blocks the table and
//! cancels the action. Once both objects have been moved the table plays a burst sound (f, l, b);
//! with the maintained sound enabled (physical setup), a later touch that moves nothing maintains it
//! for t = d2 / D.

use crate::outcome::{Bounds, Outcome, Outcomes, Space};
use serde::{Deserialize, Serialize};

/// The table's geometry and its objects' initial places.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// Height of the table top in the robot body frame (m).
    pub z: f64,
    /// Extent of the top along x (m).
    pub x: [f64; 2],
    /// Extent of the top along y (m).
    pub y: [f64; 2],
    /// Thickness of the table's solid volume below its top, for collisions (m).
    #[serde(default = "TableConfig::default_thickness")]
    pub thickness: f64,
    /// Radius R of the objects (m).
    #[serde(default = "TableConfig::default_radius")]
    pub object_radius: f64,
    /// Initial centres of the blue and the green object (none, or exactly two).
    #[serde(default)]
    pub objects: Vec<[f64; 2]>,
    /// Whether a touch after the burst maintains the sound (Omega5, physical setup).
    #[serde(default)]
    pub maintained_sound: bool,
    /// What a collision or a blocked touch cancels.
    #[serde(default)]
    pub cancel_rule: CancelRule,
}

/// What a cancelled primitive (a collision, a blocked touch) takes away from its action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CancelRule {
    /// The paper's (section 4.1): the motor action "is cancelled and reaches no outcomes", the
    /// steps before the cancelled primitive included.
    #[default]
    WholeAction,
    /// The cancelled primitive and the ones after it reach nothing; the steps before keep their
    /// outcomes (this project's rule before issue 15, kept for comparison).
    LaterPrimitives,
}

impl TableConfig {
    fn default_thickness() -> f64 {
        0.25
    }
    fn default_radius() -> f64 {
        0.04
    }

    /// The table diagonal D.
    pub fn diagonal(&self) -> f64 {
        (self.x[1] - self.x[0]).hypot(self.y[1] - self.y[0])
    }

    /// Whether a point of the plane lies on the table top.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.x[0] && p[0] <= self.x[1] && p[1] >= self.y[0] && p[1] <= self.y[1]
    }

    /// The touch rule: the tip moving from `prev` to `tip` (body frame) crosses the table top
    /// downwards inside the rectangle; the touch is the crossing point. The simulated world
    /// ([`crate::embodiment::YumiArm`]) and the table process (from the arm's joint feedback)
    /// both use it.
    pub fn crossing(&self, prev: [f64; 3], tip: [f64; 3]) -> Option<[f64; 2]> {
        if prev[2] >= self.z && tip[2] < self.z {
            let a = (prev[2] - self.z) / (prev[2] - tip[2]);
            let p = [
                prev[0] + (tip[0] - prev[0]) * a,
                prev[1] + (tip[1] - prev[1]) * a,
            ];
            if self.contains(p) {
                return Some(p);
            }
        }
        None
    }

    /// The bounds of an outcome space on this table.
    pub fn bounds(&self, space: Space) -> Bounds {
        let (x, y) = (self.x, self.y);
        match space {
            Space::Omega0 | Space::Omega1 | Space::Omega2 => {
                Bounds::new(&[x[0], y[0]], &[x[1], y[1]])
            }
            Space::Omega3 => Bounds::new(&[x[0], y[0], x[0], y[0]], &[x[1], y[1], x[1], y[1]]),
            Space::Omega4 => Bounds::new(&[-1.0, -1.0, 0.05], &[1.0, 1.0, 1.0]),
            Space::Omega5 => Bounds::new(&[-1.0, -1.0, 0.05, 0.0], &[1.0, 1.0, 1.0, 1.0]),
        }
    }

    /// The burst sound (f, l, b) for the blue object at `blue` and the green one at `green`.
    pub fn burst_sound(&self, blue: [f64; 2], green: [f64; 2]) -> [f64; 3] {
        let d = self.diagonal();
        let corners = [
            [self.x[0], self.y[0]],
            [self.x[0], self.y[1]],
            [self.x[1], self.y[0]],
            [self.x[1], self.y[1]],
        ];
        let d_min = corners
            .iter()
            .map(|c| dist(*c, blue))
            .fold(f64::INFINITY, f64::min);
        let f = (d / 4.0 - d_min) * 4.0 / d;
        let r_min = 2.0 * self.object_radius;
        // The objects never overlap, so r >= r_min; clamp against rounding.
        let r = dist(blue, green).max(r_min);
        let l = 1.0 - 2.0 * (r.ln() - r_min.ln()) / (d.ln() - r_min.ln());
        let phi = (green[1] - blue[1]).atan2(green[0] - blue[0]);
        let b = (phi.abs() / std::f64::consts::PI) * 0.95 + 0.05;
        [f, l, b]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// What a touch did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TouchEffect {
    /// Touched an empty place.
    Touch,
    /// Picked object i.
    Pick(usize),
    /// Placed object i.
    Place(usize),
    /// Maintained the burst sound.
    Maintain,
}

/// Why the table blocked a touch (the action is cancelled).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Blocked {
    /// Touched the other object while holding one.
    OtherObject,
    /// The placed disk would overlap the other one.
    Overlap,
}

/// The table's state during one episode. [`TableState::new`] is the reset state.
#[derive(Debug, Clone, PartialEq)]
pub struct TableState {
    pub objects: Vec<[f64; 2]>,
    pub moved: Vec<bool>,
    pub held: Option<usize>,
    pub last_touch: Option<[f64; 2]>,
    pub burst: Option<[f64; 3]>,
    pub maintained: Option<[f64; 4]>,
}

impl TableState {
    pub fn new(cfg: &TableConfig) -> Self {
        TableState {
            objects: cfg.objects.clone(),
            moved: vec![false; cfg.objects.len()],
            held: None,
            last_touch: None,
            burst: None,
            maintained: None,
        }
    }

    /// Applies a touch at `p` (a point on the table top). On `Err` the state is unchanged.
    pub fn touch(&mut self, cfg: &TableConfig, p: [f64; 2]) -> Result<TouchEffect, Blocked> {
        let r = cfg.object_radius;
        let effect = if let Some(i) = self.held {
            for (j, &o) in self.objects.iter().enumerate() {
                if j == i {
                    continue;
                }
                let d = dist(p, o);
                if d < r {
                    return Err(Blocked::OtherObject);
                }
                if d < 2.0 * r {
                    return Err(Blocked::Overlap);
                }
            }
            self.objects[i] = p;
            self.moved[i] = true;
            self.held = None;
            self.maintained = None;
            TouchEffect::Place(i)
        } else if let Some((i, _)) = self
            .objects
            .iter()
            .enumerate()
            .map(|(i, &o)| (i, dist(p, o)))
            .filter(|&(_, d)| d < r)
            .min_by(|a, b| a.1.total_cmp(&b.1))
        {
            self.held = Some(i);
            TouchEffect::Pick(i)
        } else if cfg.maintained_sound && self.burst.is_some() {
            let green = self.objects[1];
            self.maintained = self
                .burst
                .map(|[f, l, b]| [f, l, b, dist(p, green) / cfg.diagonal()]);
            TouchEffect::Maintain
        } else {
            TouchEffect::Touch
        };
        self.last_touch = Some(p);
        if self.objects.len() == 2 && self.moved.iter().all(|&m| m) {
            self.burst = Some(cfg.burst_sound(self.objects[0], self.objects[1]));
        }
        Ok(effect)
    }

    /// Every outcome reached so far, in every space of the paper.
    pub fn outcomes(&self) -> Outcomes {
        let mut o = Outcomes::default();
        o.set(Space::Omega0, self.last_touch.map(|p| Outcome::new(&p)));
        if self.objects.len() == 2 {
            let [b, g] = [self.objects[0], self.objects[1]];
            if self.moved[0] {
                o.set(Space::Omega1, Some(Outcome::new(&b)));
            }
            if self.moved[1] {
                o.set(Space::Omega2, Some(Outcome::new(&g)));
            }
            if self.moved[0] && self.moved[1] {
                o.set(Space::Omega3, Some(Outcome::new(&[b[0], b[1], g[0], g[1]])));
            }
        }
        o.set(Space::Omega4, self.burst.map(|s| Outcome::new(&s)));
        o.set(Space::Omega5, self.maintained.map(|s| Outcome::new(&s)));
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> TableConfig {
        TableConfig {
            z: 0.15,
            x: [0.15, 0.55],
            y: [-0.30, 0.30],
            thickness: 0.25,
            object_radius: 0.04,
            objects: vec![[0.25, -0.10], [0.45, 0.10]],
            maintained_sound: true,
            cancel_rule: CancelRule::WholeAction,
        }
    }

    #[test]
    fn pick_then_place_moves_the_object() {
        let cfg = table();
        let mut s = TableState::new(&cfg);
        assert_eq!(s.touch(&cfg, [0.26, -0.09]), Ok(TouchEffect::Pick(0)));
        assert!(
            s.outcomes().get(Space::Omega1).is_none(),
            "a picked object has not moved yet"
        );
        assert_eq!(s.touch(&cfg, [0.30, 0.20]), Ok(TouchEffect::Place(0)));
        let o = s.outcomes();
        assert_eq!(o.get(Space::Omega1).unwrap().as_slice(), &[0.30, 0.20]);
        assert_eq!(o.get(Space::Omega0).unwrap().as_slice(), &[0.30, 0.20]);
        assert!(o.get(Space::Omega2).is_none());
        assert!(o.get(Space::Omega4).is_none());
    }

    #[test]
    fn touching_the_other_object_while_holding_blocks() {
        let cfg = table();
        let mut s = TableState::new(&cfg);
        s.touch(&cfg, [0.25, -0.10]).unwrap();
        let before = s.clone();
        assert_eq!(s.touch(&cfg, [0.45, 0.11]), Err(Blocked::OtherObject));
        assert_eq!(s, before, "a blocked touch changes nothing");
    }

    #[test]
    fn placing_where_disks_overlap_blocks() {
        let cfg = table();
        let mut s = TableState::new(&cfg);
        s.touch(&cfg, [0.25, -0.10]).unwrap();
        assert_eq!(s.touch(&cfg, [0.45 - 0.06, 0.10]), Err(Blocked::Overlap));
        // 2R away exactly is allowed.
        assert_eq!(
            s.touch(&cfg, [0.45 - 0.0801, 0.10]),
            Ok(TouchEffect::Place(0))
        );
    }

    #[test]
    fn burst_sound_after_both_moved_and_maintained_after() {
        let cfg = table();
        let mut s = TableState::new(&cfg);
        for p in [[0.25, -0.10], [0.35, 0.0], [0.45, 0.10], [0.45, 0.0]] {
            s.touch(&cfg, p).unwrap();
        }
        let burst = *s.outcomes().get(Space::Omega4).unwrap();
        assert_eq!(burst.as_slice(), &cfg.burst_sound([0.35, 0.0], [0.45, 0.0]));
        assert!(
            s.outcomes().get(Space::Omega5).is_none(),
            "a maintained sound needs a touch after the burst"
        );
        assert_eq!(s.touch(&cfg, [0.15, -0.30]), Ok(TouchEffect::Maintain));
        let m = *s.outcomes().get(Space::Omega5).unwrap();
        let d2 = (0.45f64 - 0.15).hypot(0.30);
        assert!((m.as_slice()[3] - d2 / cfg.diagonal()).abs() < 1e-12);
        assert_eq!(&m.as_slice()[..3], burst.as_slice());
    }

    #[test]
    fn sound_formulas_at_known_positions() {
        let cfg = table();
        let d = cfg.diagonal();
        // Blue at a corner: d_min = 0, f = 1. Green straight along +x: phi = 0, b = 0.05.
        let [f, l, b] = cfg.burst_sound([0.15, -0.30], [0.15 + 0.08, -0.30]);
        assert!((f - 1.0).abs() < 1e-12);
        assert!((l - 1.0).abs() < 1e-12, "r = r_min gives l = 1");
        assert!((b - 0.05).abs() < 1e-12);
        // Blue at the centre: d_min = D/2, f = -1. Green at distance D behind it: phi = pi, l = -1.
        let [f, l, b] = cfg.burst_sound([0.35, 0.0], [0.35 - d, 0.0]);
        assert!((f + 1.0).abs() < 1e-12);
        assert!((l + 1.0).abs() < 1e-12);
        assert!((b - 1.0).abs() < 1e-12);
        // Green at +y from blue: phi = pi/2, b = 0.525.
        let [_, _, b] = cfg.burst_sound([0.35, 0.0], [0.35, 0.2]);
        assert!((b - 0.525).abs() < 1e-12);
    }

    #[test]
    fn without_maintained_sound_a_later_touch_is_a_touch() {
        let mut cfg = table();
        cfg.maintained_sound = false;
        let mut s = TableState::new(&cfg);
        for p in [[0.25, -0.10], [0.35, 0.0], [0.45, 0.10], [0.45, 0.0]] {
            s.touch(&cfg, p).unwrap();
        }
        assert_eq!(s.touch(&cfg, [0.2, 0.2]), Ok(TouchEffect::Touch));
        assert!(s.outcomes().get(Space::Omega5).is_none());
    }
}
