//! Time the robust synthesis of the paper's waypoint problem.
use sightline_lti::Mat;
use sightline_robust::synthesis::*;

fn main() {
    use sightline_lti::models::{double_integrator, tracking_error_form, InputScaling};
    let plant = double_integrator(2, 0.1, InputScaling::Unit).unwrap();
    let sys = tracking_error_form(&plant).unwrap();
    let t: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(200);
    for ft in [false, true] {
        for obj in [RobustObjective::L1, RobustObjective::H2] {
            let p = RobustProblem {
                system: sys.clone(),
                q_sqrt: Mat::identity(4, 4),
                r_sqrt: Mat::identity(2, 2),
                horizon: t,
                feedthrough: ft,
                objective: obj,
                model: ErrorModel {
                    slope: 0.25,
                    r0: 0.05,
                    radius: 1.0,
                },
                task: WaypointTask {
                    delta_ref: 0.01,
                    r_ref: 0.05,
                    tracking_states: None,
                },
                search: SearchSettings::default(),
                solver: Default::default(),
            };
            if let Ok(g) = std::env::var("GAMMA") {
                let g: f64 = g.parse().unwrap();
                let mut solver = p.solver.clone();
                if let Ok(t) = std::env::var("TOL") {
                    solver.tolerance = t.parse().unwrap();
                }
                solver.verbose = std::env::var("VERBOSE").is_ok();
                let s = sightline_sls::synthesize(&p.at_gamma(g).unwrap(), &solver).unwrap();
                println!("single gamma={g}: {} obj={} iters={} attempts={} redundant={} secs={:.4} vars={}", s.status, s.objective, s.diagnostics.iterations, s.diagnostics.attempts, s.diagnostics.redundant_rows, s.diagnostics.total_seconds, s.diagnostics.variables);
                for c in &s.constraints {
                    println!(
                        "   constraint {}: lhs {:.12} bound {:.12} slack {:.3e}",
                        c.name,
                        c.lhs,
                        c.bound,
                        c.bound - c.lhs
                    );
                }
                continue;
            }
            let r = robust_synthesis(&p).unwrap();
            println!(
                "ft={ft} {obj:?}: status={} gamma_min={:.8} gamma={:.6} obj={:.9} solves={} secs={:.3}",
                r.status, r.gamma_min.unwrap_or(f64::NAN), r.gamma.unwrap_or(f64::NAN), r.objective.unwrap_or(f64::NAN), r.solves, r.seconds
            );
            if std::env::var("SHOW").is_ok() {
                for s in &r.search {
                    println!(
                        "   gamma={:.8} obj={:?} {} iters={} attempts={} secs={:.3}",
                        s.gamma, s.objective, s.status, s.iterations, s.attempts, s.seconds
                    );
                }
            }
        }
    }
}
