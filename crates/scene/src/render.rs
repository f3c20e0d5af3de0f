//! The ray caster.
//!
//! # Why this design
//!
//! The world is a ground plane plus boxes standing on it, and the camera is level. Two facts make
//! an analytic ray caster much cheaper than a general one:
//!
//! * **Columns.** A level pinhole camera maps every vertical world line to an image column, and
//!   the horizontal part of the ray through pixel `(u, v)` does not depend on `v`. Intersecting
//!   that 2D ray with every box footprint (a slab test) once per column gives, for each box, its
//!   entry distance and the interval of rows whose rays meet it (the rays through a column form a
//!   plane, its intersection with a convex box is convex, so the rows form one interval). Sorting
//!   the few hits of a column by distance and painting rows nearest-first gives exact visibility
//!   as *spans* `(first row, last row, hit)`; the per-pixel work is a lookup in a handful of spans.
//!   Cost per frame: `O(columns x visible objects)` for visibility (objects outside the field of
//!   view are culled once per frame) plus `O(pixels)` for shading.
//! * **Rows.** The road is the plane `z = 0`: along an image row the ground depth is constant,
//!   `Z = h / y_n` (camera height `h`, normalised row coordinate `y_n`), and the ground point moves
//!   linearly with the column, so it costs two additions per pixel.
//!
//! The ray parameter is the **depth along the optical axis** (the direction
//! `forward + x_n right - y_n up` has unit forward component), so depth maps come for free.
//!
//! **Band-limited textures.** Every pattern (lane lines and dashes, paving joints, windows, doors,
//! noise on asphalt, grass and leaves) is filtered analytically by the pixel's footprint on the
//! surface (the footprint vectors `d p / d u`, `d p / d v` are known in closed form): stripes and
//! pulse trains are box-filtered exactly (the integral of a periodic pulse train is piecewise
//! linear), value noise octaves fade out once their wavelength approaches the footprint, and
//! band edges on the ground (asphalt / kerb / sidewalk) are box-filtered in the radial direction.
//! Far patterns therefore converge to their mean colour instead of shimmering, while near
//! patterns keep sharp corners (window corners, dash ends, kerb lines) for feature detectors.
//! Object silhouettes are not filtered at one sample per pixel; `CameraSpec::supersample = n`
//! averages `n x n` samples per pixel (every silhouette and texture then band-limited further),
//! which is how small frames for learned features should be rendered.
//!
//! **Determinism.** Each column's visibility and each pixel's colour is a pure function of the
//! scene, camera, pose and pixel index, evaluated by the same code in the same order whatever the
//! thread that runs it; rayon only decides *which* thread computes a fixed chunk, so frames are
//! byte-identical for every thread count.

use rayon::prelude::*;

use crate::camera::{CameraSpec, Frame, Pose};
use crate::world::{Scene, SceneBox, Texture};
use crate::SceneError;

/// Most hits kept per column (the nearest ones; farther boxes are hidden in practice).
const MAX_HITS: usize = 12;
/// Most visible spans per column.
pub(crate) const MAX_SPANS: usize = 2 * MAX_HITS + 1;
/// Boxes nearer than this (metres) along a ray are ignored (the camera is inside or touching
/// them): a camera inside an object sees through it.
const NEAR: f32 = 0.05;
/// Boxes farther than this (metres) are culled.
const FAR: f64 = 2000.0;
/// Columns per rayon task (visibility) and output rows per rayon task (shading): fixed, so the
/// split of the work does not depend on the thread count.
const COLS_PER_TASK: usize = 32;
const ROWS_PER_TASK: usize = 4;

/// A box as seen from this frame's camera: camera position and axes in the box's frame.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Prep {
    obj: u32,
    /// Camera position in box coordinates.
    o: [f32; 2],
    /// Camera forward and right in box coordinates.
    f: [f32; 2],
    r: [f32; 2],
    half: [f32; 2],
    z: [f32; 2],
    /// Lambertian light factor of the four side faces (-a, +a, -b, +b).
    light: [f32; 4],
}

/// A box met by a column's ray.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ColumnHit {
    obj: u32,
    /// Entry distance (optical-axis depth) through the side face.
    s_in: f32,
    /// Face entered: 0 = -a, 1 = +a, 2 = -b, 3 = +b.
    face: u8,
    /// Coordinate along the face (metres from its edge), its change per sample column, and the
    /// face's width.
    u: f32,
    du: f32,
    width: f32,
    light: f32,
}

/// Rows `v0..=v1` (sample rows) of a column see `hit`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Span {
    v0: u32,
    v1: u32,
    hit: ColumnHit,
}

/// Renders one frame of `scene` seen by `camera` from the vehicle pose `pose`.
pub fn render(scene: &Scene, camera: &CameraSpec, pose: &Pose) -> Result<Frame, SceneError> {
    let mut frame = Frame::new(camera);
    render_into(scene, camera, pose, &mut frame)?;
    Ok(frame)
}

/// [`render`] into an existing frame, reusing its buffers (no allocation once the frame has the
/// camera's size; a frame of another size is resized).
pub fn render_into(
    scene: &Scene,
    camera: &CameraSpec,
    pose: &Pose,
    frame: &mut Frame,
) -> Result<(), SceneError> {
    camera.validate()?;
    pose.validate()?;
    let ctx = Ctx::new(scene, camera, pose);
    let n = camera.pixels();
    frame.width = camera.width;
    frame.height = camera.height;
    frame.pose = *pose;
    frame.rgb.resize(3 * n, 0);
    frame.depth.resize(n, 0.0);
    let sc = &mut frame.scratch;

    // Cull: boxes whose bounding circle is in front of the camera and inside the field of view.
    sc.preps.clear();
    for (i, b) in scene.boxes.iter().enumerate() {
        if let Some(p) = ctx.prepare(i, b) {
            sc.preps.push(p);
        }
    }

    // Visibility per sample column.
    let cols = ctx.cols;
    sc.spans.resize(cols * MAX_SPANS, Span::default());
    sc.span_count.resize(cols, 0);
    let preps = &sc.preps;
    sc.spans
        .par_chunks_mut(COLS_PER_TASK * MAX_SPANS)
        .zip(sc.span_count.par_chunks_mut(COLS_PER_TASK))
        .enumerate()
        .for_each(|(task, (spans, counts))| {
            for (k, count) in counts.iter_mut().enumerate() {
                let col = task * COLS_PER_TASK + k;
                let out = &mut spans[k * MAX_SPANS..(k + 1) * MAX_SPANS];
                *count = ctx.column(col, preps, out) as u16;
            }
        });

    // Shading per output row.
    let w = camera.width as usize;
    let ss = ctx.ss;
    let spans = &sc.spans;
    let counts = &sc.span_count;
    let n_tasks = (camera.height as usize).div_ceil(ROWS_PER_TASK);
    let accum_len = if ss > 1 { 3 * w } else { 0 };
    sc.accum.resize(n_tasks * accum_len, 0.0);
    let accum_chunk = accum_len.max(1);
    if sc.accum.is_empty() {
        sc.accum.resize(n_tasks, 0.0);
    }
    frame
        .rgb
        .par_chunks_mut(ROWS_PER_TASK * 3 * w)
        .zip(frame.depth.par_chunks_mut(ROWS_PER_TASK * w))
        .zip(sc.accum.par_chunks_mut(accum_chunk))
        .enumerate()
        .for_each(|(task, ((rgb, depth), acc))| {
            for (k, (rgb_row, depth_row)) in rgb
                .chunks_exact_mut(3 * w)
                .zip(depth.chunks_exact_mut(w))
                .enumerate()
            {
                let row = task * ROWS_PER_TASK + k;
                ctx.shade_row(row, spans, counts, rgb_row, depth_row, acc);
            }
        });
    Ok(())
}

/// Per-frame constants.
struct Ctx<'a> {
    scene: &'a Scene,
    ss: usize,
    cols: usize,
    rows: usize,
    /// Camera centre, height, forward and right (world).
    cam: [f64; 2],
    h: f32,
    fwd: [f64; 2],
    right: [f64; 2],
    /// Sample-grid intrinsics: `x_n = (col - cx_s) / fx_s` for sample column `col`.
    fx_s: f32,
    fy_s: f32,
    cx_s: f32,
    cy_s: f32,
    xn_max: f64,
    ring: Ring,
    sun: [f64; 2],
}

/// Ground bands around the ring centre (radii, metres).
#[derive(Clone, Copy)]
struct Ring {
    c: [f32; 2],
    /// Band edges: park | walk | kerb | road | kerb | walk | lots.
    edges: [f32; 6],
    /// Radius of the dashed centre line.
    centre_line: f32,
}

const ASPHALT: [f32; 3] = [0.26, 0.26, 0.27];
const MARKING: [f32; 3] = [0.88, 0.87, 0.82];
const KERB: [f32; 3] = [0.66, 0.65, 0.62];
const PAVING: [f32; 3] = [0.58, 0.56, 0.53];
const JOINT: [f32; 3] = [0.40, 0.39, 0.37];
const GRASS: [f32; 3] = [0.30, 0.42, 0.18];
const GRAVEL: [f32; 3] = [0.50, 0.47, 0.41];
const HORIZON: [f32; 3] = [0.82, 0.86, 0.92];
const ZENITH: [f32; 3] = [0.33, 0.52, 0.84];
const DOOR: [f32; 3] = [0.28, 0.18, 0.11];
const WHITE: [f32; 3] = [0.92, 0.92, 0.90];
/// Distance (metres) at which haze reaches half strength.
const HAZE: f32 = 900.0;

impl<'a> Ctx<'a> {
    fn new(scene: &'a Scene, camera: &CameraSpec, pose: &Pose) -> Self {
        let ss = camera.supersample as usize;
        let s = ss as f64;
        let c = camera.centre(pose);
        let (sy, cy) = pose.yaw.sin_cos();
        // Sample (a, b) of pixel (u, v) sits at u + (a + 0.5)/n - 0.5: in sample coordinates
        // col = u n + a, so u_pos = (col + 0.5)/n - 0.5 and x_n = (u_pos - cx)/fx
        // = (col - cx_s)/fx_s with fx_s = n fx, cx_s = n (cx + 0.5) - 0.5.
        let cx_s = s * (camera.cx + 0.5) - 0.5;
        let cy_s = s * (camera.cy + 0.5) - 0.5;
        let xn_max = (camera
            .cx
            .abs()
            .max((f64::from(camera.width) - camera.cx).abs())
            + 1.0)
            / camera.fx;
        let st = scene.settings;
        let r = st.loop_radius;
        let w = st.lane_width;
        let road_in = r - 1.5 * w;
        let road_out = r + 0.5 * w;
        let edges = [
            road_in - st.kerb_width - st.sidewalk_width,
            road_in - st.kerb_width,
            road_in,
            road_out,
            road_out + st.kerb_width,
            road_out + st.kerb_width + st.sidewalk_width,
        ]
        .map(|e| e as f32);
        let sun_az = 40f64.to_radians();
        Self {
            scene,
            ss,
            cols: camera.width as usize * ss,
            rows: camera.height as usize * ss,
            cam: [c[0], c[1]],
            h: c[2] as f32,
            fwd: [cy, sy],
            right: [sy, -cy],
            fx_s: (s * camera.fx) as f32,
            fy_s: (s * camera.fy) as f32,
            cx_s: cx_s as f32,
            cy_s: cy_s as f32,
            xn_max,
            ring: Ring {
                c: [0.0, r as f32],
                edges,
                centre_line: (r - 0.5 * w) as f32,
            },
            sun: [sun_az.cos(), sun_az.sin()],
        }
    }

    /// The box in this frame's camera coordinates, or `None` if it cannot be seen.
    fn prepare(&self, i: usize, b: &SceneBox) -> Option<Prep> {
        let d = [b.centre[0] - self.cam[0], b.centre[1] - self.cam[1]];
        let radius = b.half[0].hypot(b.half[1]);
        let zf = d[0] * self.fwd[0] + d[1] * self.fwd[1];
        let xr = d[0] * self.right[0] + d[1] * self.right[1];
        if zf + radius <= f64::from(NEAR) || zf - radius > FAR {
            return None;
        }
        if xr.abs() - radius > (zf + radius) * self.xn_max {
            return None;
        }
        let (ax, bx) = (b.axis, [-b.axis[1], b.axis[0]]);
        let to_local = |v: [f64; 2]| -> [f32; 2] {
            [
                (v[0] * ax[0] + v[1] * ax[1]) as f32,
                (v[0] * bx[0] + v[1] * bx[1]) as f32,
            ]
        };
        let normals = [[-ax[0], -ax[1]], ax, [-bx[0], -bx[1]], bx];
        let light = normals.map(|n| {
            let l = n[0] * self.sun[0] + n[1] * self.sun[1];
            (0.68 + 0.32 * l) as f32
        });
        Some(Prep {
            obj: i as u32,
            o: to_local([-d[0], -d[1]]),
            f: to_local(self.fwd),
            r: to_local(self.right),
            half: [b.half[0] as f32, b.half[1] as f32],
            z: [b.z[0] as f32, b.z[1] as f32],
            light,
        })
    }

    /// Visible spans of sample column `col`, sorted by first row; returns their number.
    #[allow(clippy::needless_range_loop)] // k indexes four parallel arrays
    fn column(&self, col: usize, preps: &[Prep], out: &mut [Span]) -> usize {
        let xn = (col as f32 - self.cx_s) / self.fx_s;
        let mut hits = [(ColumnHit::default(), 0i64, 0i64); MAX_HITS];
        let mut nh = 0usize;
        let last_row = self.rows as i64 - 1;
        for p in preps {
            let dl = [p.f[0] + xn * p.r[0], p.f[1] + xn * p.r[1]];
            let mut tn = f32::NEG_INFINITY;
            let mut tf = f32::INFINITY;
            let mut face = 0u8;
            let mut miss = false;
            for k in 0..2 {
                if dl[k].abs() < 1e-12 {
                    if p.o[k].abs() > p.half[k] {
                        miss = true;
                    }
                    continue;
                }
                let inv = 1.0 / dl[k];
                let mut t0 = (-p.half[k] - p.o[k]) * inv;
                let mut t1 = (p.half[k] - p.o[k]) * inv;
                let mut side = 0u8;
                if t0 > t1 {
                    std::mem::swap(&mut t0, &mut t1);
                    side = 1;
                }
                if t0 > tn {
                    tn = t0;
                    face = 2 * k as u8 + side;
                }
                tf = tf.min(t1);
            }
            if miss || tn >= tf || tn < NEAR {
                continue;
            }
            // Rows whose rays meet z in [z0, z1] for some s in [tn, tf]: y_n = (h - z) / s.
            let (z0, z1) = (p.z[0], p.z[1]);
            let yn_min = (self.h - z1) / if self.h > z1 { tf } else { tn };
            let yn_max = (self.h - z0) / if self.h > z0 { tn } else { tf };
            let lo = (self.cy_s + self.fy_s * yn_min).ceil() as i64;
            let hi = (self.cy_s + self.fy_s * yn_max).floor() as i64;
            let (lo, hi) = (lo.max(0), hi.min(last_row));
            if lo > hi {
                continue;
            }
            let k = (face / 2) as usize;
            let j = 1 - k;
            let u = p.o[j] + tn * dl[j] + p.half[j];
            let du = tn * (p.r[j] - p.r[k] * dl[j] / dl[k]) / self.fx_s;
            let hit = ColumnHit {
                obj: p.obj,
                s_in: tn,
                face,
                u,
                du,
                width: 2.0 * p.half[j],
                light: p.light[face as usize],
            };
            // Insert sorted by entry distance, keeping the nearest MAX_HITS.
            let mut pos = nh;
            while pos > 0 && hits[pos - 1].0.s_in > tn {
                pos -= 1;
            }
            if pos >= MAX_HITS {
                continue;
            }
            let end = nh.min(MAX_HITS - 1);
            let mut q = end;
            while q > pos {
                hits[q] = hits[q - 1];
                q -= 1;
            }
            hits[pos] = (hit, lo, hi);
            nh = (nh + 1).min(MAX_HITS);
        }
        // Paint nearest first: each hit takes the rows of its interval nobody nearer took.
        let mut free = [(0i64, 0i64); MAX_SPANS + 1];
        free[0] = (0, last_row);
        let mut nf = 1usize;
        let mut ns = 0usize;
        for &(hit, lo, hi) in &hits[..nh] {
            let mut next = [(0i64, 0i64); MAX_SPANS + 1];
            let mut nn = 0usize;
            for &(a, b) in &free[..nf] {
                if hi < a || lo > b {
                    next[nn] = (a, b);
                    nn += 1;
                    continue;
                }
                if ns < out.len() {
                    out[ns] = Span {
                        v0: lo.max(a) as u32,
                        v1: hi.min(b) as u32,
                        hit,
                    };
                    ns += 1;
                }
                if a < lo && nn < next.len() {
                    next[nn] = (a, lo - 1);
                    nn += 1;
                }
                if hi < b && nn < next.len() {
                    next[nn] = (hi + 1, b);
                    nn += 1;
                }
            }
            free = next;
            nf = nn;
        }
        out[..ns].sort_unstable_by_key(|s| s.v0);
        ns
    }

    /// Shades output row `row` into `rgb` (3 bytes per pixel) and `depth`.
    fn shade_row(
        &self,
        row: usize,
        spans: &[Span],
        counts: &[u16],
        rgb: &mut [u8],
        depth: &mut [f32],
        acc: &mut [f32],
    ) {
        let ss = self.ss;
        if ss == 1 {
            self.shade_sample_row(row, spans, counts, |col, c, z| {
                rgb[3 * col] = to_u8(c[0]);
                rgb[3 * col + 1] = to_u8(c[1]);
                rgb[3 * col + 2] = to_u8(c[2]);
                depth[col] = z;
            });
            return;
        }
        acc.fill(0.0);
        let mid = ss / 2;
        for a in 0..ss {
            self.shade_sample_row(row * ss + a, spans, counts, |col, c, z| {
                let px = col / ss;
                acc[3 * px] += c[0];
                acc[3 * px + 1] += c[1];
                acc[3 * px + 2] += c[2];
                if a == mid && col % ss == mid {
                    depth[px] = z;
                }
            });
        }
        let norm = 1.0 / (ss * ss) as f32;
        for (o, a) in rgb.iter_mut().zip(acc.iter()) {
            *o = to_u8(a * norm);
        }
    }

    /// Shades every sample of sample row `srow`, calling `put(sample column, colour, depth)`.
    fn shade_sample_row(
        &self,
        srow: usize,
        spans: &[Span],
        counts: &[u16],
        mut put: impl FnMut(usize, [f32; 3], f32),
    ) {
        let yn = (srow as f32 - self.cy_s) / self.fy_s;
        let sky = sky_colour(yn);
        let ground = yn > 1e-6;
        // Ground point and footprint along this row (linear in the column).
        let (z, mut p, dp, mut dpr, ddpr) = if ground {
            let z = self.h / yn;
            let xn0 = -self.cx_s / self.fx_s;
            let dxn = 1.0 / self.fx_s;
            let f = [self.fwd[0] as f32, self.fwd[1] as f32];
            let r = [self.right[0] as f32, self.right[1] as f32];
            // Relative to the ring centre (keeps f32 values small).
            let cam = [
                self.cam[0] as f32 - self.ring.c[0],
                self.cam[1] as f32 - self.ring.c[1],
            ];
            let p0 = [
                cam[0] + z * (f[0] + xn0 * r[0]),
                cam[1] + z * (f[1] + xn0 * r[1]),
            ];
            let dp = [z * dxn * r[0], z * dxn * r[1]];
            let kz = z * z / (self.h * self.fy_s);
            let dpr0 = [kz * (f[0] + xn0 * r[0]), kz * (f[1] + xn0 * r[1])];
            let ddpr = [kz * dxn * r[0], kz * dxn * r[1]];
            (z, p0, dp, dpr0, ddpr)
        } else {
            (f32::INFINITY, [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2])
        };
        let haze_ground = if ground { z / (z + HAZE) } else { 1.0 };
        for col in 0..self.cols {
            let n = counts[col] as usize;
            let cs = &spans[col * MAX_SPANS..col * MAX_SPANS + n];
            let mut seen = None;
            for s in cs {
                if s.v0 as usize > srow {
                    break;
                }
                if srow <= s.v1 as usize {
                    seen = Some(s.hit);
                    break;
                }
            }
            match seen {
                Some(hit) => {
                    let (c, d) = self.shade_box(&hit, yn, hit.u);
                    let t = d / (d + HAZE);
                    put(col, mix(c, HORIZON, t), d);
                }
                None if ground => {
                    let c = self.ground_colour(p, dp, dpr);
                    put(col, mix(c, HORIZON, haze_ground), z);
                }
                None => put(col, sky, f32::INFINITY),
            }
            if ground {
                p[0] += dp[0];
                p[1] += dp[1];
                dpr[0] += ddpr[0];
                dpr[1] += ddpr[1];
            }
        }
    }

    /// Colour and depth of a box sample on sample row coordinate `yn`.
    fn shade_box(&self, hit: &ColumnHit, yn: f32, u: f32) -> ([f32; 3], f32) {
        let b = &self.scene.boxes[hit.obj as usize];
        let (z0, z1) = (b.z[0] as f32, b.z[1] as f32);
        let z_in = self.h - yn * hit.s_in;
        if z_in > z1 && yn > 0.0 {
            // Roof seen from above.
            let s = ((self.h - z1) / yn).max(hit.s_in);
            return (b.cap_colour, s);
        }
        if z_in < z0 && yn < 0.0 {
            // Underside seen from below (crowns, signs, lamp arms).
            let s = ((self.h - z0) / yn).max(hit.s_in);
            return (scale(b.cap_colour, 0.75), s);
        }
        let s = hit.s_in;
        let v = (z_in - z0).clamp(0.0, z1 - z0);
        let fu = hit.du.abs().max(1e-5);
        let fv = (s / self.fy_s).max(1e-5);
        let light = hit.light;
        let c = match b.texture {
            Texture::Plain => scale(b.colour, light),
            Texture::Sign => {
                let inner = interval(u, 0.05, hit.width - 0.05, fu)
                    * interval(v, 0.05, (z1 - z0) - 0.05, fv);
                scale(mix(WHITE, b.colour, inner), light)
            }
            Texture::Leaves => {
                let n1 =
                    value_noise(u * 3.0 + 17.0 * hit.face as f32, v * 3.0) * fade(fu.max(fv), 0.33);
                let n2 = value_noise(u * 0.9 + 5.0, v * 0.9 + 3.0) * fade(fu.max(fv), 1.1);
                scale(b.colour, light * (1.0 + 0.35 * n1 + 0.2 * n2))
            }
            Texture::Facade {
                period,
                window_w,
                storey,
                window_h,
                sill,
                glass,
            } => {
                let height = z1 - z0;
                // Slightly darker near the ground (a smooth gradient).
                let wall = scale(b.colour, light * (0.86 + 0.14 * (v / 2.5).min(1.0)));
                let margin = interval(u, 0.7, hit.width - 0.7, fu);
                let off = 0.5 * (period - window_w) + 0.5 * (hit.width % period);
                let cols = pulse(u, period, off, window_w, fu) * margin;
                let glass = mix(glass, HORIZON, 0.25 * (v / height.max(1.0)));
                let glass = scale(glass, 0.85 + 0.15 * light);
                if v < storey {
                    // Ground floor: a door in the middle of the face and shop windows.
                    let mid = 0.5 * hit.width;
                    let door = interval(u, mid - 0.6, mid + 0.6, fu) * interval(v, 0.0, 2.3, fv);
                    let shop = cols
                        * interval(v, 0.8, 2.6, fv)
                        * (1.0 - interval(u, mid - 1.2, mid + 1.2, fu));
                    let c = mix(wall, glass, shop);
                    mix(c, scale(DOOR, light), door)
                } else {
                    let top = interval(v, storey, height - 0.7, fv);
                    let rows = pulse(v, storey, sill, window_h, fv);
                    mix(wall, glass, cols * rows * top)
                }
            }
        };
        (c, s)
    }

    /// Ground colour at `p` (relative to the ring centre), footprint vectors `dp` (per sample
    /// column) and `dpr` (per sample row).
    fn ground_colour(&self, p: [f32; 2], dp: [f32; 2], dpr: [f32; 2]) -> [f32; 3] {
        let rho = (p[0] * p[0] + p[1] * p[1]).sqrt().max(1e-6);
        let n = [p[0] / rho, p[1] / rho];
        let fr =
            ((n[0] * dp[0] + n[1] * dp[1]).abs() + (n[0] * dpr[0] + n[1] * dpr[1]).abs()).max(1e-5);
        let fx = dp[0].abs() + dpr[0].abs();
        let fy = dp[1].abs() + dpr[1].abs();
        let fiso = fx.max(fy);
        let h = 0.5 * fr;
        let e = &self.ring.edges;
        let mut c = [0.0f32; 3];
        // Band k spans [e[k-1], e[k]) (open ends at k = 0 and 6).
        for k in 0..7 {
            let a = if k == 0 { f32::NEG_INFINITY } else { e[k - 1] };
            let b = if k == 6 { f32::INFINITY } else { e[k] };
            let overlap = (rho + h).min(b) - (rho - h).max(a);
            if overlap <= 0.0 {
                continue;
            }
            let wgt = (overlap / (2.0 * h)).min(1.0);
            let bc = match k {
                0 => {
                    let n1 = value_noise(p[0] * 0.7, p[1] * 0.7) * fade(fiso, 1.4);
                    let n2 = value_noise(p[0] * 3.0 + 7.0, p[1] * 3.0) * fade(fiso, 0.33);
                    scale(GRASS, 1.0 + 0.15 * n1 + 0.12 * n2)
                }
                1 | 5 => paving(p, fx, fy),
                2 | 4 => KERB,
                3 => self.road(p, rho, n, dp, dpr, fr, fiso),
                _ => {
                    let n1 = value_noise(p[0] * 2.0 + 3.0, p[1] * 2.0) * fade(fiso, 0.5);
                    scale(GRAVEL, 1.0 + 0.1 * n1)
                }
            };
            c[0] += wgt * bc[0];
            c[1] += wgt * bc[1];
            c[2] += wgt * bc[2];
        }
        c
    }

    /// Asphalt with edge lines and the dashed centre line.
    #[allow(clippy::too_many_arguments)]
    fn road(
        &self,
        p: [f32; 2],
        rho: f32,
        n: [f32; 2],
        dp: [f32; 2],
        dpr: [f32; 2],
        fr: f32,
        fiso: f32,
    ) -> [f32; 3] {
        let e = &self.ring.edges;
        let n1 = value_noise(p[0] * 1.1, p[1] * 1.1) * fade(fiso, 0.9);
        let n2 = value_noise(p[0] * 4.0 + 11.0, p[1] * 4.0) * fade(fiso, 0.25);
        let base = scale(ASPHALT, 1.0 + 0.10 * n1 + 0.08 * n2);
        let lw = 0.15;
        let mut m = interval(rho, e[2] + 0.3, e[2] + 0.3 + lw, fr)
            + interval(rho, e[3] - 0.3 - lw, e[3] - 0.3, fr);
        let cl = self.ring.centre_line;
        if (rho - cl).abs() < 0.5 * lw + fr {
            let across = interval(rho, cl - 0.5 * lw, cl + 0.5 * lw, fr);
            if across > 0.0 {
                // Arc length along the centre line; footprint along the tangent.
                let t = [-n[1], n[0]];
                let ft = ((t[0] * dp[0] + t[1] * dp[1]).abs()
                    + (t[0] * dpr[0] + t[1] * dpr[1]).abs())
                .max(1e-5);
                let s = p[1].atan2(p[0]) * cl;
                m += across * pulse(s + 1000.0 * 6.0, 6.0, 0.0, 3.0, ft);
            }
        }
        mix(base, MARKING, m.min(1.0))
    }
}

/// Paving slabs (0.75 m, world-aligned) with joints and a little per-slab variation.
fn paving(p: [f32; 2], fx: f32, fy: f32) -> [f32; 3] {
    const P: f32 = 0.75;
    let jx = pulse(p[0], P, 0.0, 0.035, fx);
    let jy = pulse(p[1], P, 0.0, 0.035, fy);
    let joint = 1.0 - (1.0 - jx) * (1.0 - jy);
    let cell = hash2((p[0] / P).floor() as i32, (p[1] / P).floor() as i32);
    let var = (cell - 0.5) * 0.12 * fade(fx.max(fy), P);
    mix(scale(PAVING, 1.0 + var), JOINT, joint)
}

fn sky_colour(yn: f32) -> [f32; 3] {
    // Elevation grows with -y_n; the sky darkens towards the zenith.
    let t = (-yn).max(0.0);
    let t = t / (1.0 + t);
    let t = t.sqrt();
    mix(HORIZON, ZENITH, t)
}

#[inline]
fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

#[inline]
fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
fn scale(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Mean of the indicator of `[a, b]` over `[x - w/2, x + w/2]` (a box-filtered edge pair).
#[inline]
fn interval(x: f32, a: f32, b: f32, w: f32) -> f32 {
    let h = 0.5 * w;
    (((x + h).min(b) - (x - h).max(a)) / w).clamp(0.0, 1.0)
}

/// Mean over `[x - w/2, x + w/2]` of the pulse train that is 1 on `[k P + a, k P + a + d]`.
///
/// Exact: the train's integral is `I(x) = floor((x - a)/P) d + clamp(frac, 0, d)`, so the mean is
/// `(I(x + w/2) - I(x - w/2)) / w`.
#[inline]
fn pulse(x: f32, period: f32, a: f32, d: f32, w: f32) -> f32 {
    if w >= 4.0 * period {
        return d / period;
    }
    let integral = |t: f32| {
        let q = ((t - a) / period).floor();
        q * d + (t - a - q * period).clamp(0.0, d)
    };
    ((integral(x + 0.5 * w) - integral(x - 0.5 * w)) / w).clamp(0.0, 1.0)
}

/// Weight of a noise octave of wavelength `lambda` at footprint `w`: 1 for small footprints,
/// fading to 0 as the footprint reaches the wavelength (band-limiting).
#[inline]
fn fade(w: f32, lambda: f32) -> f32 {
    let t = (1.0 - w / lambda).clamp(0.0, 1.0);
    t * t
}

/// Deterministic hash of a lattice point to `[0, 1)`.
#[inline]
fn hash2(i: i32, j: i32) -> f32 {
    let mut h = (i as u32).wrapping_mul(0x8da6_b343) ^ (j as u32).wrapping_mul(0xd816_3841);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}

/// Smooth value noise in `[-1, 1]` with unit lattice spacing.
#[inline]
fn value_noise(x: f32, y: f32) -> f32 {
    let (xf, yf) = (x.floor(), y.floor());
    let (i, j) = (xf as i32, yf as i32);
    let (tx, ty) = (x - xf, y - yf);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(i, j);
    let b = hash2(i + 1, j);
    let c = hash2(i, j + 1);
    let d = hash2(i + 1, j + 1);
    let top = a + (b - a) * sx;
    let bot = c + (d - c) * sx;
    2.0 * (top + (bot - top) * sy) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulse_is_the_exact_box_filter_of_the_train() {
        // Brute-force average of the indicator over the window.
        for &(x, w) in &[(0.3f32, 0.1f32), (1.7, 0.9), (-2.2, 2.5), (5.0, 0.01)] {
            let n = 20_000;
            let mut s = 0.0f64;
            for k in 0..n {
                let t = x - 0.5 * w + w * (k as f32 + 0.5) / n as f32;
                let m = (t - 0.25).rem_euclid(1.5);
                if m <= 0.5 {
                    s += 1.0;
                }
            }
            let brute = (s / n as f64) as f32;
            let exact = pulse(x, 1.5, 0.25, 0.5, w);
            assert!(
                (brute - exact).abs() < 2e-3,
                "x {x} w {w}: {brute} vs {exact}"
            );
        }
        // Wide footprints converge to the duty cycle.
        assert!((pulse(0.1, 1.0, 0.0, 0.25, 100.0) - 0.25).abs() < 1e-6);
    }

    #[test]
    fn interval_coverage() {
        assert_eq!(interval(0.0, -1.0, 1.0, 0.1), 1.0);
        assert_eq!(interval(5.0, -1.0, 1.0, 0.1), 0.0);
        assert!((interval(1.0, -1.0, 1.0, 0.2) - 0.5).abs() < 1e-6);
    }
}
