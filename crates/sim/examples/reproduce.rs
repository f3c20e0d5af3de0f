//! Runs the synthetic experiment into a directory (what `sightline reproduce synthetic` does).
//!
//! ```sh
//! cargo run --release -p sightline-sim --example reproduce -- OUT_DIR [CONFIG.toml] [--force]
//! ```
use sightline_sim::{reproduce_synthetic, RunOptions, SyntheticConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let force = args.iter().any(|a| a == "--force");
    let pos: Vec<&String> = args
        .iter()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let Some(out) = pos.first() else {
        eprintln!("usage: reproduce OUT_DIR [CONFIG.toml] [--force]");
        std::process::exit(2);
    };
    let cfg = match pos.get(1) {
        Some(path) => {
            let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
                eprintln!("cannot read {path}: {e}");
                std::process::exit(2)
            });
            SyntheticConfig::from_toml_str(&text).unwrap_or_else(|e| {
                eprintln!("error: {e}");
                std::process::exit(2)
            })
        }
        None => SyntheticConfig::default(),
    };
    let opts = RunOptions {
        force,
        progress: true,
        command_line: args.clone(),
    };
    match reproduce_synthetic(&cfg, std::path::Path::new(out), &opts) {
        Ok(s) => {
            let em = &s.error_model;
            println!(
                "R0 = {:.4}, S = {:.4}, r = {} (auto: {}), Delta_ref = {:.4}, r_ref = {:.4}, lambda = {:e}",
                em.model.r0, em.model.slope, em.model.radius, em.radius_auto, em.task.delta_ref, em.task.r_ref, s.data.lambda
            );
            for c in &em.candidates {
                println!(
                    "  candidate r = {}: S = {:.4}, gamma_min = {:?} ({})",
                    c.radius,
                    c.slope,
                    c.gamma_min,
                    c.status.as_str()
                );
            }
            for c in &s.controllers {
                println!(
                    "{:12} certified gamma {:?} |Phi_xe| {:?} worst tracking median {:?} [{:?}, {:?}] exit X_gamma {:?} max e {:?} left view {:?} violations {:?} synth {:.2}s",
                    c.label, c.certified_gamma, c.phi_xe_l1, c.worst_tracking_median, c.worst_tracking_q25, c.worst_tracking_q75,
                    c.safe_set_exit_share, c.max_perception_error, c.left_view_share,
                    c.certificate_check.map(|k| k.violations()), c.synthesis_seconds
                );
            }
            println!("times: {:?}", s.times);
            println!("certificate violations: {}", s.certificate_violations);
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
