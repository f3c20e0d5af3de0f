//! Visual odometry on the dashboard camera (`sightline_vo` on `sightline_scene` frames): the
//! camera-pose conventions between the two crates, and `sightline bench --vo`.
//!
//! The scene's camera is level and looks along the vehicle's heading; `sightline_vo` uses
//! OpenCV's camera axes (x right, y down, z forward) and world-to-camera poses `X_c = R X_w + t`.
//! So the rows of `R` are the vehicle's right `(sin yaw, -cos yaw, 0)`, down `(0, 0, -1)` and
//! heading `(cos yaw, sin yaw, 0)`, and `t = -R c` with `c` the camera centre.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_scene::{CameraSpec, Frame, Pose};
use sightline_vo::{Database, GrayImage, Intrinsics, PosedFrame, VoSettings};

use crate::error::SimError;

fn scene_err(e: sightline_scene::SceneError) -> SimError {
    SimError::Stage {
        stage: "render",
        message: e.to_string(),
    }
}

/// World-to-camera pose of the dashboard camera at vehicle pose `p` (camera axes: x = the
/// vehicle's right, y = down, z = the heading; OpenCV's).
pub fn camera_pose(spec: &CameraSpec, p: &Pose) -> sightline_vo::Pose {
    use nalgebra::{Matrix3, Rotation3, Vector3};
    let c = spec.centre(p);
    let (s, co) = p.yaw.sin_cos();
    let rot =
        Rotation3::from_matrix_unchecked(Matrix3::new(s, -co, 0.0, 0.0, 0.0, -1.0, co, s, 0.0));
    let t = -(rot * Vector3::new(c[0], c[1], c[2]));
    sightline_vo::Pose {
        rotation: rot,
        translation: t,
    }
}

/// The vehicle pose of a camera pose: heading from the optical axis (projected on the ground),
/// position = camera centre moved back by `mount.forward` along it.
pub fn vehicle_pose(spec: &CameraSpec, p: &sightline_vo::Pose) -> Pose {
    let c = p.camera_center();
    let m = p.rotation.matrix();
    let yaw = m[(2, 1)].atan2(m[(2, 0)]);
    Pose::new(
        c.x - spec.mount.forward * yaw.cos(),
        c.y - spec.mount.forward * yaw.sin(),
        yaw,
    )
}

/// A 64-bit FNV-1a hash of every 97th pixel: the RANSAC seed of a frame (a function of the
/// image only, so a frame gets the same seed whichever thread, rollout or stage sees it).
pub fn image_seed(g: &GrayImage) -> u64 {
    g.as_slice()
        .iter()
        .step_by(97)
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
        })
}

pub(crate) fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    Some(sorted[i])
}

/// CPU time of the calling thread in seconds (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`,
/// nanosecond resolution; `None` where it is unavailable). Used next to wall time because the
/// benchmark machine is shared: wall time then measures the other jobs too. (The scheduler
/// statistics of `/proc/thread-self/schedstat`, used before, are updated only at scheduler
/// ticks, too coarse for a millisecond query.)
pub fn thread_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec into `ts`, a valid, exclusively borrowed
        // local; the clock id is a constant the platform defines.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return Some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9);
        }
    }
    None
}

/// `sightline bench --vo` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoBenchSettings {
    /// Resolutions to measure `(width, height)`.
    pub resolutions: Vec<(u32, u32)>,
    /// Query frames per resolution.
    pub queries: usize,
}

impl Default for VoBenchSettings {
    fn default() -> Self {
        Self {
            resolutions: vec![(800, 600), (400, 300)],
            queries: 40,
        }
    }
}

/// Timings at one resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoBenchRow {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Median wall time of one localisation (ORB + candidates + matching + PnP), one thread (ms).
    pub query_ms_median: f64,
    /// Median thread CPU time of one localisation (ms; `clock_gettime` thread CPU clock; = wall where it is unavailable).
    pub query_cpu_ms_median: f64,
    /// Median wall time of the ORB extraction alone, one thread (ms).
    pub features_ms_median: f64,
    /// Median thread CPU time of the ORB extraction (ms).
    pub features_cpu_ms_median: f64,
    /// Wall time to render the database frames (s, all threads).
    pub database_render_s: f64,
    /// Wall time to build the database from rendered frames (features, landmarks, vocabulary;
    /// s, all threads).
    pub database_build_s: f64,
    /// Threads used by the database build.
    pub database_threads: usize,
    /// Queries localised.
    pub queries: usize,
    /// Queries that failed.
    pub failures: usize,
    /// Median position error of the queries (metres).
    pub median_error_m: Option<f64>,
}

/// The `sightline bench --vo` result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoBench {
    /// `query_ms_median` at the experiment's resolution (the default config's camera).
    pub query_ms_median: f64,
    /// `features_ms_median` at the experiment's resolution.
    pub features_ms_median: f64,
    /// The experiment's resolution.
    pub experiment_resolution: (u32, u32),
    /// Every measured resolution.
    pub rows: Vec<VoBenchRow>,
    /// `/proc/loadavg` when the benchmark ended (the machine may be shared).
    pub loadavg: Option<String>,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Measures the database build and one-thread localisation at each resolution.
pub fn bench_vo(
    settings: &VoBenchSettings,
    experiment_resolution: (u32, u32),
) -> Result<VoBench, SimError> {
    use sightline_scene::{render, Scene, SceneSettings};
    let scene = Scene::generate(0, &SceneSettings::default()).map_err(scene_err)?;
    let lp = scene.reference_loop();
    let vo = VoSettings::default();
    let mut rows = Vec::new();
    let mut res = settings.resolutions.clone();
    if !res.contains(&experiment_resolution) {
        res.push(experiment_resolution);
    }
    for &(w, h) in &res {
        let spec = CameraSpec::carla_dashboard(w, h);
        let poses = lp.poses(200);
        let t = Instant::now();
        let frames: Vec<Result<Frame, SimError>> = poses
            .par_iter()
            .map(|p| render(&scene, &spec, p).map_err(scene_err))
            .collect();
        let mut fr = Vec::new();
        for f in frames {
            fr.push(f?);
        }
        let database_render_s = t.elapsed().as_secs_f64();
        let grays: Vec<GrayImage> = fr
            .iter()
            .map(|f| GrayImage::from_rgb(w as usize, h as usize, &f.rgb))
            .collect::<Result<_, _>>()?;
        let posed: Vec<PosedFrame<'_>> = fr
            .iter()
            .zip(&grays)
            .zip(&poses)
            .map(|((f, g), p)| PosedFrame {
                image: g,
                depth: &f.depth,
                pose: camera_pose(&spec, p),
            })
            .collect();
        let k = Intrinsics {
            fx: spec.fx,
            fy: spec.fy,
            cx: spec.cx,
            cy: spec.cy,
        };
        let t = Instant::now();
        let db = Database::build(&posed, k, vo.clone())?;
        let database_build_s = t.elapsed().as_secs_f64();
        drop(posed);
        let ex = db.extractor()?;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut qw, mut qc, mut fw, mut fc, mut errs) = (vec![], vec![], vec![], vec![], vec![]);
        let mut failures = 0;
        for _ in 0..settings.queries {
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let lat: f64 = rng.random_range(-1.0..=1.0);
            let b = lp.pose_at_phase(phi);
            let (sn, c) = b.yaw.sin_cos();
            let q = Pose::new(b.x + lat * sn, b.y - lat * c, b.yaw);
            let f = render(&scene, &spec, &q).map_err(scene_err)?;
            let g = GrayImage::from_rgb(w as usize, h as usize, &f.rgb)?;
            let (c0, t0) = (thread_cpu_seconds(), Instant::now());
            let feats = ex.extract(&g)?;
            let (c1, t1) = (thread_cpu_seconds(), Instant::now());
            std::hint::black_box(&feats);
            let r = db.localise(&g, image_seed(&g));
            let (c2, t2) = (thread_cpu_seconds(), Instant::now());
            fw.push((t1 - t0).as_secs_f64() * 1e3);
            qw.push((t2 - t1).as_secs_f64() * 1e3);
            match (c0, c1, c2) {
                (Some(a), Some(b), Some(c)) => {
                    fc.push((b - a) * 1e3);
                    qc.push((c - b) * 1e3);
                }
                _ => {
                    fc.push((t1 - t0).as_secs_f64() * 1e3);
                    qc.push((t2 - t1).as_secs_f64() * 1e3);
                }
            }
            match r {
                Ok(l) => {
                    let v = vehicle_pose(&spec, &l.pose);
                    errs.push((v.x - q.x).abs().max((v.y - q.y).abs()));
                }
                Err(e) if e.is_localisation_failure() => failures += 1,
                Err(e) => return Err(e.into()),
            }
        }
        errs.sort_by(f64::total_cmp);
        rows.push(VoBenchRow {
            width: w,
            height: h,
            query_ms_median: median(&mut qw),
            query_cpu_ms_median: median(&mut qc),
            features_ms_median: median(&mut fw),
            features_cpu_ms_median: median(&mut fc),
            database_render_s,
            database_build_s,
            database_threads: rayon::current_num_threads(),
            queries: settings.queries,
            failures,
            median_error_m: percentile(&errs, 0.5),
        });
    }
    let exp = rows
        .iter()
        .find(|r| (r.width, r.height) == experiment_resolution)
        .cloned()
        .expect("the experiment resolution is measured");
    Ok(VoBench {
        query_ms_median: exp.query_ms_median,
        features_ms_median: exp.features_ms_median,
        experiment_resolution,
        rows,
        loadavg: std::fs::read_to_string("/proc/loadavg")
            .ok()
            .map(|s| s.trim().to_string()),
    })
}
