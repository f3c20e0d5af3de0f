//! The procedural town: settings, the reference loop, and the objects generated from a seed.
//!
//! # Layout (default settings, metres, world frame of [`crate::camera`])
//!
//! The **reference loop** is a circle of radius `R = loop_radius` (40 m) centred at `(0, R)`:
//! it passes through the origin heading along `+x` and is driven counter-clockwise. It is the
//! centre line of the driving lane of a ring road (right-hand traffic, so the oncoming lane is on
//! the inside, towards the centre). Measured by the distance `rho` from the ring centre:
//!
//! | band | rho (default) |
//! |---|---|
//! | inner park (grass, trees) | `< R - 1.5 w - k - s` |
//! | inner sidewalk (tiles) / kerb | `s` = 3 m / `k` = 0.25 m |
//! | road: two lanes of width `w` = 3.5 m | `[R - 1.5 w, R + 0.5 w]` = [34.75, 41.75] |
//! | solid edge lines (0.15 m) 0.3 m inside each road edge; dashed centre line at `R - 0.5 w` (3 m dash, 3 m gap) | |
//! | outer kerb / outer sidewalk | 0.25 m / 3 m |
//! | building lots (gravel) | beyond |
//!
//! Buildings (boxes with facades: windows on every floor, a door and shop windows on the ground
//! floor, colours and heights drawn from the seed) line both sides of the ring, a ring of taller
//! background buildings stands further out, lamp poles and signs stand on the outer sidewalk and
//! trees on the inner one, all at irregular intervals, plus low bollards. Everything is an
//! axis-aligned box in its own frame (oriented boxes in the world) standing on or floating above
//! the ground plane.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Pose, SceneError};

/// Settings of the procedural town (every field has a documented default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneSettings {
    /// Radius of the reference loop, the centre line of the driving lane (metres) \[40\].
    pub loop_radius: f64,
    /// Lane width (metres) \[3.5\]; the road has two lanes.
    pub lane_width: f64,
    /// Sidewalk width on each side (metres) \[3\].
    pub sidewalk_width: f64,
    /// Kerb width (metres) \[0.25\].
    pub kerb_width: f64,
    /// Distance from the sidewalk's outer edge to the building fronts (metres) \[1\].
    pub building_setback: f64,
    /// Range of building heights (metres) \[6, 24\].
    pub building_height: [f64; 2],
    /// Range of building widths along the road (metres) \[8, 20\].
    pub building_width: [f64; 2],
    /// Range of gaps between neighbouring buildings (metres) \[1, 6\].
    pub building_gap: [f64; 2],
    /// Range of distances between lamp poles / signs on the outer sidewalk (metres) \[10, 28\].
    pub pole_spacing: [f64; 2],
    /// Range of distances between trees on the inner sidewalk (metres) \[8, 22\].
    pub tree_spacing: [f64; 2],
    /// Add a ring of taller background buildings 30-45 m behind the outer row \[true\].
    pub background: bool,
}

impl Default for SceneSettings {
    fn default() -> Self {
        Self {
            loop_radius: 40.0,
            lane_width: 3.5,
            sidewalk_width: 3.0,
            kerb_width: 0.25,
            building_setback: 1.0,
            building_height: [6.0, 24.0],
            building_width: [8.0, 20.0],
            building_gap: [1.0, 6.0],
            pole_spacing: [10.0, 28.0],
            tree_spacing: [8.0, 22.0],
            background: true,
        }
    }
}

impl SceneSettings {
    /// Checks every field: positive finite sizes, ordered ranges, and a loop large enough for
    /// the road, sidewalks and inner buildings (`loop_radius >= 2 (1.5 lane_width + kerb_width +
    /// sidewalk_width + building_setback) + 8`).
    pub fn validate(&self) -> Result<(), SceneError> {
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SceneError::invalid(
                    format!("settings.{field}"),
                    v,
                    "must be positive and finite",
                ))
            }
        };
        pos("lane_width", self.lane_width)?;
        pos("sidewalk_width", self.sidewalk_width)?;
        pos("kerb_width", self.kerb_width)?;
        pos("building_setback", self.building_setback)?;
        for (field, r, min) in [
            ("building_height", self.building_height, 0.5),
            ("building_width", self.building_width, 1.0),
            ("building_gap", self.building_gap, 0.0),
            ("pole_spacing", self.pole_spacing, 1.0),
            ("tree_spacing", self.tree_spacing, 1.0),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] >= min && r[1] >= r[0]) {
                return Err(SceneError::invalid(
                    format!("settings.{field}"),
                    format!("[{}, {}]", r[0], r[1]),
                    format!("must be a range [lo, hi] with {min} <= lo <= hi, finite"),
                ));
            }
        }
        let inner =
            1.5 * self.lane_width + self.kerb_width + self.sidewalk_width + self.building_setback;
        let min_r = 2.0 * inner + 8.0;
        if !(self.loop_radius.is_finite() && self.loop_radius >= min_r) {
            return Err(SceneError::invalid(
                "settings.loop_radius",
                self.loop_radius,
                format!(
                    "must be at least {min_r:.2} m for these lane, kerb, sidewalk and setback widths"
                ),
            ));
        }
        if self.loop_radius > 5000.0 {
            return Err(SceneError::invalid(
                "settings.loop_radius",
                self.loop_radius,
                "at most 5000 m",
            ));
        }
        Ok(())
    }
}

/// The experiment's reference loop: a circle driven counter-clockwise, passing through the
/// origin heading along `+x`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferenceLoop {
    /// Centre of the circle (metres): `(0, radius)`.
    pub centre: [f64; 2],
    /// Radius (metres).
    pub radius: f64,
}

impl ReferenceLoop {
    /// Length of the loop (metres).
    pub fn length(&self) -> f64 {
        std::f64::consts::TAU * self.radius
    }

    /// The pose at phase `phi` (radians): position `centre + radius (sin phi, -cos phi)`, heading
    /// `phi` (the tangent, counter-clockwise). `phi = 0` is the origin heading along `+x`.
    pub fn pose_at_phase(&self, phi: f64) -> Pose {
        let (s, c) = phi.sin_cos();
        Pose::new(
            self.centre[0] + self.radius * s,
            self.centre[1] - self.radius * c,
            phi,
        )
    }

    /// The pose after driving `s` metres from the origin.
    pub fn pose_at_arclength(&self, s: f64) -> Pose {
        self.pose_at_phase(s / self.radius)
    }

    /// `n` poses evenly spaced around the loop, starting at the origin.
    pub fn poses(&self, n: usize) -> Vec<Pose> {
        (0..n)
            .map(|k| self.pose_at_phase(std::f64::consts::TAU * k as f64 / n as f64))
            .collect()
    }

    /// The loop in the plant's state units for a [`crate::PlantToPose`] scale of
    /// `metres_per_unit`: `(centre, radius)`, i.e. the circle `centre / m`, `radius / m`.
    pub fn in_state_units(&self, metres_per_unit: f64) -> ([f64; 2], f64) {
        (
            [
                self.centre[0] / metres_per_unit,
                self.centre[1] / metres_per_unit,
            ],
            self.radius / metres_per_unit,
        )
    }
}

/// How a box is textured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Texture {
    /// A building facade: windows on a grid, door and shop windows on the ground floor.
    Facade {
        /// Horizontal window period (metres).
        period: f32,
        /// Window width (metres).
        window_w: f32,
        /// Storey height (metres).
        storey: f32,
        /// Window height (metres).
        window_h: f32,
        /// Sill height above the storey's floor (metres).
        sill: f32,
        /// Glass colour.
        glass: [f32; 3],
    },
    /// Foliage: band-limited value noise.
    Leaves,
    /// Plain colour (poles, trunks, bollards).
    Plain,
    /// A sign panel: a white border around the colour.
    Sign,
}

/// An oriented box standing on (or floating above) the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SceneBox {
    /// Footprint centre (metres).
    pub centre: [f64; 2],
    /// Unit vector of the box's first horizontal axis (its `a` axis).
    pub axis: [f64; 2],
    /// Half extents along `a` and along `b` = `axis` rotated by +90 degrees (metres).
    pub half: [f64; 2],
    /// Bottom and top heights (metres).
    pub z: [f64; 2],
    /// Base colour (sRGB, 0..1).
    pub colour: [f32; 3],
    /// Roof / underside colour.
    pub cap_colour: [f32; 3],
    /// Texture.
    pub texture: Texture,
}

/// A generated town: its settings, seed and objects. Immutable; share it between threads.
#[derive(Debug, Clone)]
pub struct Scene {
    pub(crate) settings: SceneSettings,
    pub(crate) seed: u64,
    pub(crate) boxes: Vec<SceneBox>,
}

const WALL_COLOURS: [[f32; 3]; 10] = [
    [0.78, 0.70, 0.58], // sandstone
    [0.62, 0.33, 0.26], // brick
    [0.86, 0.84, 0.78], // cream
    [0.55, 0.57, 0.60], // concrete
    [0.70, 0.56, 0.40], // ochre
    [0.48, 0.55, 0.62], // blue grey
    [0.80, 0.62, 0.55], // salmon
    [0.42, 0.40, 0.38], // dark stone
    [0.90, 0.88, 0.86], // white render
    [0.60, 0.66, 0.52], // sage
];

const SIGN_COLOURS: [[f32; 3]; 3] = [[0.75, 0.10, 0.10], [0.10, 0.25, 0.65], [0.95, 0.75, 0.10]];

impl Scene {
    /// Generates the town for `seed` (every random choice comes from a ChaCha8 stream seeded with
    /// it, so the same seed and settings give the same town everywhere).
    pub fn generate(seed: u64, settings: &SceneSettings) -> Result<Scene, SceneError> {
        settings.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let s = settings;
        let r = s.loop_radius;
        let w = s.lane_width;
        let c = [0.0, r];
        let road_in = r - 1.5 * w;
        let road_out = r + 0.5 * w;
        let walk_out = road_out + s.kerb_width + s.sidewalk_width;
        let walk_in = road_in - s.kerb_width - s.sidewalk_width;
        let mut boxes = Vec::new();

        // Outer row: front faces tangent to the circle at rho = front (corners lie further out).
        let front = walk_out + s.building_setback;
        ring_of_buildings(&mut rng, s, c, front, true, [0.0, 0.0], &mut boxes);
        // Inner row: corners kept at rho <= front_in (the chord's middle is nearer the centre).
        let front_in = walk_in - s.building_setback;
        ring_of_buildings(&mut rng, s, c, front_in, false, [0.0, 0.0], &mut boxes);
        if s.background {
            let bg = front + 30.0;
            let hb = [s.building_height[1] * 0.8, s.building_height[1] * 2.0];
            ring_of_buildings(&mut rng, s, c, bg, true, hb, &mut boxes);
        }

        // Lamp poles and signs on the outer sidewalk (0.5 m from the kerb).
        let rho_pole = road_out + s.kerb_width + 0.5;
        let mut arc = rng.random_range(0.0..s.pole_spacing[1]);
        let total = std::f64::consts::TAU * rho_pole;
        while arc < total {
            let phi = arc / rho_pole;
            let (p, t) = on_circle(c, rho_pole, phi);
            if rng.random_range(0.0..1.0) < 0.65 {
                let h = rng.random_range(5.0..7.5);
                boxes.push(plain(p, t, [0.09, 0.09], [0.0, h], [0.35, 0.36, 0.38]));
                // The lamp arm over the road.
                let n = [-(p[0] - c[0]) / rho_pole, -(p[1] - c[1]) / rho_pole];
                let arm = [p[0] + 0.6 * n[0], p[1] + 0.6 * n[1]];
                boxes.push(plain(
                    arm,
                    t,
                    [0.08, 0.6],
                    [h - 0.15, h],
                    [0.30, 0.31, 0.33],
                ));
            } else {
                let colour = SIGN_COLOURS[rng.random_range(0..SIGN_COLOURS.len())];
                boxes.push(plain(p, t, [0.05, 0.05], [0.0, 2.9], [0.55, 0.56, 0.58]));
                // The panel faces the traffic (thin along the road), just in front of its post.
                let mut sign = plain(p, t, [0.03, 0.35], [2.1, 2.8], colour);
                sign.centre = [p[0] - 0.09 * t[0], p[1] - 0.09 * t[1]];
                sign.texture = Texture::Sign;
                boxes.push(sign);
            }
            // Bollards now and then, between poles.
            if rng.random_range(0.0..1.0) < 0.4 {
                let phi_b = (arc + 3.0) / rho_pole;
                let (pb, tb) = on_circle(c, rho_pole + 0.3, phi_b);
                boxes.push(plain(pb, tb, [0.12, 0.12], [0.0, 0.9], [0.20, 0.20, 0.22]));
            }
            arc += rng.random_range(s.pole_spacing[0]..=s.pole_spacing[1]);
        }

        // Trees on the inner sidewalk and in the park.
        let rho_tree = road_in - s.kerb_width - 1.2;
        let total = std::f64::consts::TAU * rho_tree;
        let mut arc = rng.random_range(0.0..s.tree_spacing[1]);
        while arc < total {
            let (p, t) = on_circle(c, rho_tree, arc / rho_tree);
            tree(&mut rng, p, t, &mut boxes);
            arc += rng.random_range(s.tree_spacing[0]..=s.tree_spacing[1]);
        }
        let park = front_in - 14.0;
        if park > 6.0 {
            let n = (park * park / 40.0).ceil() as usize;
            for _ in 0..n.min(200) {
                let rho = park * rng.random_range(0.0f64..1.0).sqrt();
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                let (p, t) = on_circle(c, rho, phi);
                tree(&mut rng, p, t, &mut boxes);
            }
        }

        Ok(Scene {
            settings: *settings,
            seed,
            boxes,
        })
    }

    /// The settings the scene was generated with.
    pub fn settings(&self) -> &SceneSettings {
        &self.settings
    }

    /// The seed the scene was generated from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Number of objects (boxes) in the scene.
    pub fn object_count(&self) -> usize {
        self.boxes.len()
    }

    /// The reference loop (the driving lane's centre line).
    pub fn reference_loop(&self) -> ReferenceLoop {
        ReferenceLoop {
            centre: [0.0, self.settings.loop_radius],
            radius: self.settings.loop_radius,
        }
    }

    /// A copy keeping only the first `n` objects (for timing how rendering scales with the
    /// number of objects).
    pub fn with_object_limit(&self, n: usize) -> Scene {
        let mut s = self.clone();
        s.boxes.truncate(n);
        s
    }

    /// Whether the ground point `(x, y)` lies inside an object's footprint (where a camera must
    /// not be placed). Used by tests and tools to pick valid viewpoints.
    pub fn is_inside_object(&self, x: f64, y: f64, margin: f64) -> bool {
        self.boxes.iter().any(|b| {
            let d = [x - b.centre[0], y - b.centre[1]];
            let a = d[0] * b.axis[0] + d[1] * b.axis[1];
            let bb = -d[0] * b.axis[1] + d[1] * b.axis[0];
            a.abs() <= b.half[0] + margin && bb.abs() <= b.half[1] + margin
        })
    }
}

/// Point on the circle of radius `rho` around `c` at phase `phi` (the reference loop's
/// parametrisation) and the unit tangent there.
fn on_circle(c: [f64; 2], rho: f64, phi: f64) -> ([f64; 2], [f64; 2]) {
    let (s, co) = phi.sin_cos();
    ([c[0] + rho * s, c[1] - rho * co], [co, s])
}

fn plain(p: [f64; 2], axis: [f64; 2], half: [f64; 2], z: [f64; 2], colour: [f32; 3]) -> SceneBox {
    SceneBox {
        centre: p,
        axis,
        half,
        z,
        colour,
        cap_colour: colour,
        texture: Texture::Plain,
    }
}

fn tree(rng: &mut ChaCha8Rng, p: [f64; 2], t: [f64; 2], boxes: &mut Vec<SceneBox>) {
    let crown_z = rng.random_range(2.3..3.0);
    let crown_h = rng.random_range(2.5..4.5);
    let crown_w = rng.random_range(1.0..1.8);
    let trunk = plain(p, t, [0.15, 0.15], [0.0, crown_z], [0.33, 0.24, 0.16]);
    boxes.push(trunk);
    let g = rng.random_range(0.0f32..1.0);
    let colour = [0.20 + 0.10 * g, 0.38 + 0.10 * g, 0.14];
    boxes.push(SceneBox {
        centre: p,
        axis: t,
        half: [crown_w, crown_w],
        z: [crown_z, crown_z + crown_h],
        colour,
        cap_colour: [colour[0] * 0.6, colour[1] * 0.6, colour[2] * 0.6],
        texture: Texture::Leaves,
    });
}

/// A ring of buildings around `c`. `outward`: fronts face the centre at distance `front`, boxes
/// extend away from it; otherwise the fronts face outwards and every corner stays within
/// `front` of the centre. `height` overrides the settings' range unless it is `[0, 0]`.
fn ring_of_buildings(
    rng: &mut ChaCha8Rng,
    s: &SceneSettings,
    c: [f64; 2],
    front: f64,
    outward: bool,
    height: [f64; 2],
    boxes: &mut Vec<SceneBox>,
) {
    let hr = if height[1] > 0.0 {
        height
    } else {
        s.building_height
    };
    let total = std::f64::consts::TAU * front;
    let mut arc = rng.random_range(0.0..s.building_gap[1].max(1.0));
    let mut guard = 0;
    while guard < 10_000 {
        guard += 1;
        let width = rng.random_range(s.building_width[0]..=s.building_width[1]);
        if arc + width > total - s.building_gap[0] {
            break;
        }
        let depth = rng.random_range(8.0..16.0);
        let h = rng.random_range(hr[0]..=hr[1]);
        let phi = (arc + width / 2.0) / front;
        let (_, t) = on_circle(c, 1.0, phi);
        let n_out = [t[1], -t[0]]; // away from the centre
        let (centre, rho_mid) = if outward {
            (front + depth / 2.0, front)
        } else {
            let half_w = width / 2.0;
            let mid = (front * front - half_w * half_w).max(1.0).sqrt();
            (mid - depth / 2.0, mid)
        };
        let _ = rho_mid;
        let centre = [c[0] + centre * n_out[0], c[1] + centre * n_out[1]];
        if !outward && (centre[0] - c[0]).hypot(centre[1] - c[1]) < depth / 2.0 + 1.0 {
            arc += width;
            continue;
        }
        let colour = WALL_COLOURS[rng.random_range(0..WALL_COLOURS.len())];
        let jitter = rng.random_range(-0.04f32..0.04);
        let colour = colour.map(|v| (v + jitter).clamp(0.0, 1.0));
        let storey = rng.random_range(3.0f32..3.6);
        let period = rng.random_range(2.2f32..3.4);
        let window_w = period * rng.random_range(0.4f32..0.62);
        let window_h = storey * rng.random_range(0.45f32..0.62);
        let sill = (storey - window_h) * 0.55;
        let tint = rng.random_range(0.0f32..1.0);
        let glass = [0.16 + 0.06 * tint, 0.20 + 0.05 * tint, 0.26 + 0.04 * tint];
        boxes.push(SceneBox {
            centre,
            axis: t,
            half: [width / 2.0, depth / 2.0],
            z: [0.0, h],
            colour,
            cap_colour: [0.30, 0.29, 0.28],
            texture: Texture::Facade {
                period,
                window_w,
                storey,
                window_h,
                sill,
                glass,
            },
        });
        arc += width + rng.random_range(s.building_gap[0]..=s.building_gap[1]);
    }
}
