//! Input files for `sightline design`, made from the synthetic experiment: what a user of a real
//! perception system would log (training states and the map's outputs, samples around the
//! training states, the reference to track), here from the blurry-circle camera and ridge map of
//! `reproduce synthetic` (stage 1 of [`crate::SyntheticScenario`]).
//!
//! * `TRAIN.npz`: `states` (`N x 4`, `[p1, v1, p2, v2]`), `measurements` (`N x 2`, `p(z_d)`);
//! * `SAMPLES.npz`: for every training state `x_d`, the points of the lattice of spacing `h` in
//!   the inf-norm ball of radius `r` around its position (exactly the samples of the pipeline's
//!   lattice slope estimate, [`sightline_robust::lattice_points_in_ball`]), imaged at rest:
//!   `centers` (int64, the training index), `states` (`[p1, 0, p2, 0]`), `measurements`;
//! * `REF.csv`: header `p1,p2`, the waypoints `r_0 .. r_{K+1}` of the rollouts' reference with
//!   `K = min(rollouts.steps, period)`: every step the task bounds of `reproduce synthetic` scan;
//! * `SYSTEM.toml`: the waypoint plant (tracking-error form), `Q = I`, `R = I`, the synthesis and
//!   solver settings of the config, and `[design]` with the positions as tracked states and the
//!   rollouts' offsets.

use std::io::Cursor;
use std::path::Path;

use ndarray::{Array1, Array2};
use ndarray_npy::NpzWriter;
use sightline_robust::{lattice_points_in_ball, ErrorOracle};

use crate::config::SyntheticConfig;
use crate::data::{train_perception, TrainedPerception};
use crate::error::SimError;
use crate::types::{Reference, State, StateErrorOracle};

/// The files' contents (see the module docs).
#[derive(Debug, Clone)]
pub struct DesignData {
    /// Training states `x_d`.
    pub states: Vec<State>,
    /// `p(z_d)`.
    pub measurements: Vec<[f64; 2]>,
    /// Training index of each sample.
    pub centers: Vec<usize>,
    /// Sample states (at rest).
    pub sample_states: Vec<State>,
    /// `p(z)` at the samples.
    pub sample_measurements: Vec<[f64; 2]>,
    /// The waypoints `r_0 .. r_{K+1}`.
    pub reference: Vec<[f64; 2]>,
}

/// Stage 1 of the synthetic experiment of `cfg` and the design inputs from it; the samples are
/// the lattice of spacing `sample_radius / points_per_axis` in the ball of radius
/// `sample_radius` around every training position (the pipeline's `grid_points_per_axis`).
pub fn synthetic_design_data(
    cfg: &SyntheticConfig,
    sample_radius: f64,
    points_per_axis: usize,
) -> Result<(DesignData, TrainedPerception), SimError> {
    cfg.validate()?;
    if !(sample_radius.is_finite() && sample_radius > 0.0) || points_per_axis == 0 {
        return Err(crate::error::invalid(
            "sample_radius",
            sample_radius,
            "a radius > 0 with at least one point per axis",
        ));
    }
    let trained = train_perception(cfg)?;
    let oracle = StateErrorOracle {
        camera: &trained.camera,
        map: &trained.map,
        velocities: None,
        noise_seed: cfg.seeds().pixel_noise,
    };
    let measurements = trained
        .training_states
        .iter()
        .zip(&trained.training_errors)
        .map(|(x, e)| [x[0] + e[0], x[2] + e[1]])
        .collect();
    let h = sample_radius / points_per_axis as f64;
    let mut centers = Vec::new();
    let mut pts: Vec<Vec<f64>> = Vec::new();
    for (i, x) in trained.training_states.iter().enumerate() {
        for p in lattice_points_in_ball(&[x[0], x[2]], sample_radius, h) {
            centers.push(i);
            pts.push(p);
        }
    }
    use rayon::prelude::*;
    let errs: Vec<[f64; 2]> = pts
        .par_iter()
        .map(|p| {
            let mut e = [0.0; 2];
            oracle.error(p, &mut e);
            e
        })
        .collect();
    let sample_states = pts.iter().map(|p| [p[0], 0.0, p[1], 0.0]).collect();
    let sample_measurements = pts
        .iter()
        .zip(&errs)
        .map(|(p, e)| [p[0] + e[0], p[1] + e[1]])
        .collect();
    let reference_settings = &cfg.reference;
    let kmax = cfg
        .rollouts
        .steps
        .min(Reference::period(reference_settings));
    let reference = (0..=kmax + 1)
        .map(|k| Reference::at(reference_settings, k))
        .collect();
    Ok((
        DesignData {
            states: trained.training_states.clone(),
            measurements,
            centers,
            sample_states,
            sample_measurements,
            reference,
        },
        trained,
    ))
}

fn npz_err(what: &'static str) -> impl Fn(ndarray_npy::WriteNpzError) -> SimError {
    move |e| SimError::Stage {
        stage: "design data",
        message: format!("cannot encode {what}: {e}"),
    }
}

fn rows<const K: usize>(v: &[[f64; K]]) -> Array2<f64> {
    Array2::from_shape_fn((v.len(), K), |(i, j)| v[i][j])
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    sightline_atomic::write_atomic(path, bytes).map_err(|source| SimError::Stage {
        stage: "design data",
        message: format!("cannot write {}: {source}", path.display()),
    })
}

impl DesignData {
    /// `TRAIN.npz` bytes.
    pub fn train_npz(&self) -> Result<Vec<u8>, SimError> {
        let mut w = NpzWriter::new(Cursor::new(Vec::new()));
        w.add_array("states", &rows(&self.states))
            .map_err(npz_err("states"))?;
        w.add_array("measurements", &rows(&self.measurements))
            .map_err(npz_err("measurements"))?;
        Ok(w.finish().map_err(npz_err("TRAIN.npz"))?.into_inner())
    }

    /// `SAMPLES.npz` bytes.
    pub fn samples_npz(&self) -> Result<Vec<u8>, SimError> {
        let mut w = NpzWriter::new(Cursor::new(Vec::new()));
        let c: Array1<i64> = self.centers.iter().map(|&c| c as i64).collect();
        w.add_array("centers", &c).map_err(npz_err("centers"))?;
        w.add_array("states", &rows(&self.sample_states))
            .map_err(npz_err("states"))?;
        w.add_array("measurements", &rows(&self.sample_measurements))
            .map_err(npz_err("measurements"))?;
        Ok(w.finish().map_err(npz_err("SAMPLES.npz"))?.into_inner())
    }

    /// `REF.csv` text (header `p1,p2`; shortest round-trip decimals).
    pub fn reference_csv(&self) -> String {
        let mut s = String::from("p1,p2\n");
        for r in &self.reference {
            s.push_str(&format!("{:?},{:?}\n", r[0], r[1]));
        }
        s
    }

    /// Writes `TRAIN.npz`, `SAMPLES.npz`, `REF.csv` and `SYSTEM.toml` into `dir` (atomically).
    pub fn write_files(&self, dir: &Path, cfg: &SyntheticConfig) -> Result<(), SimError> {
        write(&dir.join("TRAIN.npz"), &self.train_npz()?)?;
        write(&dir.join("SAMPLES.npz"), &self.samples_npz()?)?;
        write(&dir.join("REF.csv"), self.reference_csv().as_bytes())?;
        write(&dir.join("SYSTEM.toml"), system_toml(cfg)?.as_bytes())?;
        Ok(())
    }
}

fn toml_matrix(m: &sightline_lti::Mat) -> String {
    let rows: Vec<String> = (0..m.nrows())
        .map(|i| {
            let r: Vec<String> = (0..m.ncols())
                .map(|j| format!("{:?}", m[(i, j)] + 0.0))
                .collect();
            format!("[{}]", r.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// `SYSTEM.toml` for `sightline design` equivalent to the robust designs of `cfg`: the waypoint
/// plant of [`crate::error_model::robust_problem`] with its weights, horizon, convention,
/// search and solver settings, the positions as tracked states, and the rollouts' offsets.
/// Settings the design command cannot express (reference noise, Gaussian initial states, a
/// design margin, fixed-bound designs) are refused.
pub fn system_toml(cfg: &SyntheticConfig) -> Result<String, SimError> {
    let ro = &cfg.rollouts;
    let sy = &cfg.synthesis;
    if ro.reference_noise > 0.0
        || ro.initial_state_std > 0.0
        || sy.design_margin > 0.0
        || sy.fixed_bound.is_some()
    {
        return Err(SimError::Stage {
            stage: "design data",
            message:
                "rollouts.reference_noise, rollouts.initial_state_std, synthesis.design_margin \
                      and synthesis.fixed_bound have no equivalent in SYSTEM.toml; set them to \
                      their defaults"
                    .into(),
        });
    }
    let d = cfg.design_settings();
    let p = crate::error_model::robust_problem(
        &d,
        sightline_robust::synthesis::ErrorModel {
            slope: 0.0,
            r0: 0.0,
            radius: 1.0,
        },
        &sightline_robust::fit::TaskBounds::with_margins((0.0, 0.0, 0.0), 0.0, 0.0, 0.0),
        sightline_robust::synthesis::RobustObjective::L1,
    )?;
    let q = p.q_sqrt.transpose() * &p.q_sqrt;
    let r = p.r_sqrt.transpose() * &p.r_sqrt;
    Ok(format!(
        "# The waypoint plant of `reproduce synthetic` (2-D double integrator, dt = {dt}, in\n\
         # tracking-error form: H = -C^T, the controller is fed y - r), Q = I, R = I.\n\
         [system]\na = {a}\nb = {b}\nc = {c}\nh = {h}\n\n[cost]\nq = {q}\nr = {r}\n\n\
         [synthesis]\nobjective = \"l1\"\nhorizon = {t}\nfeedthrough = {ft}\n\n\
         [solver]\nmax_iter = {mi}\niterative_refinement = {ir}\n\n\
         [design]\n# The perception error depends on the positions: distances and the certificate use them.\n\
         tracking_states = [0, 2]\nreference_offset = {ro_a:?}\nstart_offset = {ro_a0:?}\n\
         search_log_width = {lw:?}\nsearch_flatness = {fl:?}\nradius_candidates = {rc:?}\n",
        dt = d.dt,
        a = toml_matrix(p.system.a()),
        b = toml_matrix(p.system.b()),
        c = toml_matrix(p.system.c()),
        h = toml_matrix(p.system.h()),
        q = toml_matrix(&q),
        r = toml_matrix(&r),
        t = sy.horizon,
        ft = sy.feedthrough,
        mi = p.solver.max_iter,
        ir = p.solver.iterative_refinement,
        ro_a = ro.reference_offset,
        ro_a0 = ro.initial_position_perturbation,
        lw = p.search.log_width,
        fl = p.search.objective_flatness,
        rc = cfg.error_model.radius_candidates,
    ))
}
