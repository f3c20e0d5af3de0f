//! From the plant's state to the camera pose.
//!
//! The experiments of Section 5 drive a 2D double integrator with state
//! `x = [p1, v1, p2, v2]` (`dt = 0.1`; `C x = [p1, p2]`). The vehicle is placed at
//!
//! ```text
//! position = metres_per_unit * (p1, p2)            (metres, world frame)
//! heading  = atan2(v2, v1)                          when |(v1, v2)| >= min_speed
//!          = the previous heading                   otherwise (held)
//! ```
//!
//! So **the image depends on the position and the heading** (the direction of the velocity),
//! not on the speed. A perception map that reads positions from images therefore sees a state
//! through `(p1, p2, atan2(v2, v1))`; the error model's distance to the training data should be
//! measured on what the image depends on (at least the positions `C x`, which is what the
//! robust program tracks; two states with the same position but different headings give
//! different images).

use serde::{Deserialize, Serialize};

use crate::{Pose, SceneError};

/// Scale and heading rule from the plant's state to a vehicle [`Pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantToPose {
    /// Metres per state unit of position \[40: the default loop radius, so the state-space
    /// reference circle of radius 1 centred at `(0, 1)` is the scene's reference loop\].
    pub metres_per_unit: f64,
    /// Below this speed `|(v1, v2)|` (state units per second) the heading is held \[1e-3\].
    pub min_speed: f64,
}

impl Default for PlantToPose {
    fn default() -> Self {
        Self {
            metres_per_unit: 40.0,
            min_speed: 1e-3,
        }
    }
}

impl PlantToPose {
    /// Checks `metres_per_unit > 0` and `min_speed >= 0`, both finite.
    pub fn validate(&self) -> Result<(), SceneError> {
        if !(self.metres_per_unit.is_finite() && self.metres_per_unit > 0.0) {
            return Err(SceneError::invalid(
                "plant_to_pose.metres_per_unit",
                self.metres_per_unit,
                "must be positive and finite",
            ));
        }
        if !(self.min_speed.is_finite() && self.min_speed >= 0.0) {
            return Err(SceneError::invalid(
                "plant_to_pose.min_speed",
                self.min_speed,
                "must be non-negative and finite",
            ));
        }
        Ok(())
    }

    /// The pose of state `[p1, v1, p2, v2]`; `previous_yaw` is held when the speed is below
    /// `min_speed`.
    pub fn pose(&self, state: &[f64; 4], previous_yaw: f64) -> Pose {
        pose_from_state(state, previous_yaw, self.metres_per_unit, self.min_speed)
    }

    /// The position (state units) of a world point: the inverse of the position scale.
    pub fn state_position(&self, pose: &Pose) -> [f64; 2] {
        [pose.x / self.metres_per_unit, pose.y / self.metres_per_unit]
    }
}

/// `Pose { x: m p1, y: m p2, yaw: atan2(v2, v1) }`, with `yaw = previous_yaw` when
/// `hypot(v1, v2) < min_speed`.
pub fn pose_from_state(
    state: &[f64; 4],
    previous_yaw: f64,
    metres_per_unit: f64,
    min_speed: f64,
) -> Pose {
    let [p1, v1, p2, v2] = *state;
    let yaw = if v1.hypot(v2) >= min_speed && v1.hypot(v2) > 0.0 {
        v2.atan2(v1)
    } else {
        previous_yaw
    };
    Pose::new(metres_per_unit * p1, metres_per_unit * p2, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_follows_velocity_and_is_held_when_slow() {
        let m = PlantToPose::default();
        let p = m.pose(&[1.0, 0.0, 0.5, 2.0], 0.3);
        assert_eq!((p.x, p.y), (40.0, 20.0));
        assert!((p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let q = m.pose(&[0.0, -1.0, 0.0, 0.0], 0.3);
        assert!((q.yaw - std::f64::consts::PI).abs() < 1e-12);
        let held = m.pose(&[0.0, 1e-4, 0.0, -1e-4], 0.3);
        assert_eq!(held.yaw, 0.3);
        let zero = m.pose(&[0.0, 0.0, 0.0, 0.0], -1.0);
        assert_eq!(zero.yaw, -1.0);
    }

    #[test]
    fn the_state_circle_maps_onto_the_reference_loop() {
        // State circle of radius 1 around (0, 1), driven counter-clockwise from the origin:
        // p = (sin t, 1 - cos t), v = (cos t, sin t) (times the angular rate).
        let m = PlantToPose::default();
        let scene = crate::Scene::generate(0, &crate::SceneSettings::default()).unwrap();
        let lp = scene.reference_loop();
        for k in 0..8 {
            let t = k as f64 * 0.7;
            let state = [t.sin(), t.cos() * 0.3, 1.0 - t.cos(), t.sin() * 0.3];
            let pose = m.pose(&state, 0.0);
            let r = lp.pose_at_phase(t);
            assert!((pose.x - r.x).abs() < 1e-9 && (pose.y - r.y).abs() < 1e-9);
            let dyaw = (pose.yaw - r.yaw).rem_euclid(std::f64::consts::TAU);
            assert!(!(1e-9..=std::f64::consts::TAU - 1e-9).contains(&dyaw));
        }
        let (c, r) = lp.in_state_units(m.metres_per_unit);
        assert_eq!((c, r), ([0.0, 1.0], 1.0));
    }
}
