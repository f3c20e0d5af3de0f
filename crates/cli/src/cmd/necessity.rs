//! `sightline necessity`: the Section 4.4 example (the robustness condition is also necessary).

use crate::args::JsonArg;
use crate::{exit, output, CliError};
use sightline_robust::necessity::{necessity_example, NecessityConfig, NecessityReport};

/// The Section 4.4 example: the robustness condition is necessary as well as sufficient.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Sampling time of the double integrator.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    dt: f64,
    /// FIR horizon.
    #[arg(long, default_value_t = 200)]
    horizon: usize,
    /// Controller with feedthrough (default: strictly proper, as in the paper).
    #[arg(long)]
    feedthrough: bool,
    // `--json`: one object with `phi_xe_l1`, `slope` and `table`.
    #[command(flatten)]
    json: JsonArg,
}

/// Runs the example.
pub fn run(a: Args) -> Result<i32, CliError> {
    let cfg = NecessityConfig {
        dt: a.dt,
        horizon: a.horizon,
        feedthrough: a.feedthrough,
        ..NecessityConfig::default()
    };
    let rep = necessity_example(&cfg)?;
    output::emit(a.json.json, &rep, print_human);
    Ok(exit::OK)
}

/// Human-readable report.
pub fn print_human(r: &NecessityReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let c = &r.config;
    let conv = if c.feedthrough {
        "with feedthrough"
    } else {
        "strictly proper"
    };
    let _ = writeln!(s, "Necessity of robustness (Section 4.4): double integrator dt = {}, y = x + e(x), T = {}, {conv}", c.dt, c.horizon);
    let _ = writeln!(s, "  unconstrained H2-optimal response: ||Phi_xe||_L1 = {:.6}, so S = 1/||Phi_xe|| = {:.6} (paper: 0.276)", r.phi_xe_l1, r.slope);
    let _ = writeln!(
        s,
        "  hypothesis ||Phi_xe||_L1 = ||Phi_xe(z=1)||_inf: {:.6} vs {:.6} ({})",
        r.hypothesis.l1_norm,
        r.hypothesis.dc_gain_inf_norm,
        if r.hypothesis.holds { "holds" } else { "FAILS" }
    );
    let _ = writeln!(
        s,
        "  error derivative J = S w v' = [[{:.4}, {:.4}], [{:.4}, {:.4}]] ({} the paper's)",
        r.j[(0, 0)],
        r.j[(0, 1)],
        r.j[(1, 0)],
        r.j[(1, 1)],
        if r.j_matches_paper {
            "equals"
        } else {
            "differs from"
        }
    );
    let _ = writeln!(
        s,
        "  linearised closed loop with e = J x, for min H2 s.t. ||Phi_xe||_L1 <= alpha:"
    );
    let _ = writeln!(
        s,
        "    {:>10} {:>8} {:>14} {:>16} {:>8}",
        "alpha", "alpha*S", "||Phi_xe||_L1", "spectral radius", "stable"
    );
    for row in &r.table {
        let f = |v: Option<f64>, d: usize| v.map_or("n/a".to_string(), |x| format!("{x:.d$}"));
        let _ = writeln!(
            s,
            "    {:>10.6} {:>8.4} {:>14} {:>16} {:>8}",
            row.alpha,
            row.alpha_times_s,
            f(row.phi_xe_l1, 6),
            f(row.spectral_radius, 9),
            if row.stable { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        s,
        "  (stable means spectral radius < 1 - {:.1e}: the solver-precision margin)",
        r.stability_tolerance
    );
    for run in &r.simulation {
        let _ = writeln!(
            s,
            "  nonlinear simulation, alpha*S = {:.3}: ||x_final|| / ||x_0|| = {} ({})",
            run.alpha_times_s,
            run.final_ratio.map_or("n/a".into(), |v| format!("{v:.3e}")),
            if run.converged {
                "converges to 0"
            } else {
                "does not converge"
            }
        );
    }
    s
}
