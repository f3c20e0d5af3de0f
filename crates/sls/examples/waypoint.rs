//! Time the nominal L1 and H2 syntheses of the paper's waypoint problem.
use sightline_lti::Mat;
use sightline_sls::problem::{Block, Objective, SynthesisProblem};
use sightline_sls::{synthesize, SolverSettings};

fn main() {
    use sightline_lti::models::{double_integrator, tracking_error_form, InputScaling};
    let plant = double_integrator(2, 0.1, InputScaling::Unit).unwrap();
    let sys = tracking_error_form(&plant).unwrap();
    let h = sys.h().clone();
    let t: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(200);
    for ft in [false, true] {
        for l1 in [true, false] {
            for exploit in [true, false] {
                let w = Block::weighted(
                    &Mat::identity(4, 4),
                    &Mat::identity(2, 2),
                    &h,
                    &Mat::identity(2, 2),
                );
                let obj = if l1 {
                    Objective::L1(w)
                } else {
                    Objective::H2Squared(w)
                };
                let prob = SynthesisProblem::new(sys.clone(), t, ft, obj, vec![]).unwrap();
                let s = SolverSettings {
                    exploit_structure: exploit,
                    verbose: std::env::var("VERBOSE").is_ok(),
                    ..Default::default()
                };
                let r = synthesize(&prob, &s).unwrap();
                println!(
                    "ft={ft} l1={l1} exploit={exploit}: status={} obj={:.8} solver_obj={:.8} res={:.2e} iters={} vars={} t_total={:.4}s solver={:.4}s setup={:.4}s",
                    r.status, r.objective, r.diagnostics.solver_objective, r.residuals.map(|x| x.max()).unwrap_or(f64::NAN),
                    r.diagnostics.iterations, r.diagnostics.variables, r.diagnostics.total_seconds, r.diagnostics.solver_seconds, r.diagnostics.setup_seconds
                );
            }
        }
    }
}
