//! `sightline reproduce figure3`: the paper's Figure 3, three panels with four controllers each
//! (the run logic is `sightline_sim::figure3`).

use std::path::PathBuf;

use sightline_sim::figure3::{
    parse_alpha_list, parse_camera, parse_panels, reproduce_figure3, Figure3Options,
    Figure3Results, Panel,
};

use crate::{exit, CliError};

/// Arguments of `reproduce figure3`.
#[derive(clap::Args, Debug, Clone)]
pub struct Figure3Args {
    /// Output directory.
    #[arg(long, default_value = "out/figure3")]
    pub out: PathBuf,
    /// Rollouts per controller (default 200; 20 with --quick).
    #[arg(long)]
    pub rollouts: Option<usize>,
    /// The quick setting: 20 rollouts per controller and the small convolutional-map setting
    /// of examples/dashboard/cnn-quick.toml for panel (c).
    #[arg(long)]
    pub quick: bool,
    /// Base seed of every panel (default 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overwrite directories that already hold results.
    #[arg(long)]
    pub force: bool,
    /// Sweep alpha (the bound on ||[I 0] Phi_xe||_L1): comma-separated values for every panel,
    /// or PANEL:VALUE entries (for example 0.5,1,2 or b:0.8,b:1.6).
    #[arg(long, allow_hyphen_values = true)]
    pub alpha: Option<String>,
    /// Panels to run, a subset of a,b,c (default all three).
    #[arg(long, default_value = "a,b,c")]
    pub panels: String,
    /// Rollout camera of panel (b), WIDTHxHEIGHT (default 320x240; the paper's is 800x600).
    #[arg(long)]
    pub camera: Option<String>,
}

impl Figure3Args {
    /// The run's options (every value checked; nothing is written).
    pub fn options(&self) -> Result<Figure3Options, CliError> {
        Ok(Figure3Options {
            rollouts: self.rollouts,
            quick: self.quick,
            seed: self.seed,
            panels: parse_panels(&self.panels)?,
            alphas: match &self.alpha {
                Some(s) => parse_alpha_list(s)?,
                None => Vec::new(),
            },
            camera: self.camera.as_deref().map(parse_camera).transpose()?,
        })
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".into(), |x| format!("{x:.4}"))
}

/// The table printed after a run.
pub fn print_human(r: &Figure3Results) -> String {
    let mut out = String::new();
    for p in &r.panels {
        out.push_str(&format!(
            "{} [{}]: alpha = {:.4} (alpha_min {:.4}), data-derived S = {:.4} (1/S = {:.4}), R0 = {:.3e}, r = {:.4}\n",
            p.title, p.dir, p.alpha, p.alpha_min, p.error_model.slope, p.error_model.one_over_slope,
            p.error_model.r0, p.error_model.radius
        ));
        out.push_str(&format!(
            "  {:<12} {:>9} {:>11} {:>12} {:>10} {:>9} {:>15}\n",
            "controller",
            "rollouts",
            "||Phi_xe||",
            "worst track",
            "left",
            "failures",
            "certificate"
        ));
        for c in &p.controllers {
            let cert = match (c.certificate.status.as_str(), c.certificate.margin) {
                ("not_certified", Some(m)) => format!("missed by {:.3}", -m),
                (s, _) => s.to_string(),
            };
            out.push_str(&format!(
                "  {:<12} {:>9} {:>11} {:>12} {:>10} {:>9} {:>15}\n",
                c.label,
                c.rollouts,
                opt(c.phi_xe_l1),
                opt(c.worst_tracking_median),
                opt(c.left_share),
                c.perception_failures,
                cert
            ));
        }
    }
    if !r.sweep.is_empty() {
        out.push_str(&format!("alpha sweep: {} runs\n", r.sweep.len()));
    }
    out
}

/// Runs the command: exit 0, or 2 for bad input (nothing written).
pub fn run(args: &Figure3Args) -> Result<i32, CliError> {
    let opts = args.options()?;
    let run = sightline_sim::RunOptions {
        force: args.force,
        progress: true,
        command_line: std::env::args().collect(),
    };
    let t0 = std::time::Instant::now();
    let r = reproduce_figure3(&opts, &args.out, &run)?;
    print!("{}", print_human(&r));
    println!(
        "results written to {} (figure3.png, figure3.svg, figure3.json, panel directories {}) in {:.1} s",
        args.out.display(),
        opts.panels
            .iter()
            .map(|p: &Panel| p.dir())
            .collect::<Vec<_>>()
            .join(", "),
        t0.elapsed().as_secs_f64()
    );
    Ok(exit::OK)
}
