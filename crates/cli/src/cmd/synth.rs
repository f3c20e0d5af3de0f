//! `sightline synth`: a nominal (or, with `[robust]`, robust) synthesis and its summary.

use crate::args::JsonArg;
use crate::{exit, output};
use sightline_front::config::Config;
use sightline_front::{export, presets, robust, synth, CliError, Verdict};
use std::path::PathBuf;

/// Solve a synthesis problem (nominal, or robust with a [robust] table) and print a summary.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// TOML config (see the README for the format).
    config: Option<PathBuf>,
    /// Use a built-in config instead (`sightline presets` lists them).
    #[arg(long, conflicts_with = "config")]
    preset: Option<String>,
    #[command(flatten)]
    json: JsonArg,
    /// Write the controller to this JSON file and, beside it, the same name with `.npz`
    /// (dense A, B, C, D, dt and the FIR taps for numpy / python-control); both atomically.
    #[arg(long)]
    save: Option<PathBuf>,
}

fn load_config(config: Option<PathBuf>, preset: Option<String>) -> Result<Config, CliError> {
    match (config, preset) {
        (Some(p), None) => Config::from_path(&p),
        (None, Some(name)) => Config::from_toml(presets::preset(&name)?, &format!("preset {name}")),
        (None, None) => Err(CliError::Usage(
            "give a CONFIG.toml or --preset NAME (try --preset paper-waypoint)".into(),
        )),
        (Some(_), Some(_)) => Err(CliError::Usage(
            "give either a CONFIG.toml or --preset, not both".into(),
        )),
    }
}

/// Runs `synth`.
pub fn run(a: Args) -> Result<i32, CliError> {
    let json = a.json.json;
    let cfg = load_config(a.config, a.preset)?;
    if json && cfg.solver.verbose {
        return Err(CliError::invalid(
            "solver.verbose",
            "cannot be combined with --json: the solver's log is printed to stdout; drop one of them",
        ));
    }
    // The JSON printed is the summary stored in the saved file (the same value).
    let (status, response, value) = if cfg.robust.is_some() {
        let (r, rep) = robust::run(&cfg)?;
        let value = serde_json::to_value(&rep).expect("reports serialise");
        output::emit(json, &value, |_| robust::print_human(&rep));
        (r.status, r.response, value)
    } else {
        let (s, rep) = synth::run_nominal(&cfg)?;
        let value = serde_json::to_value(&rep).expect("reports serialise");
        output::emit(json, &value, |_| synth::print_human(&rep));
        (s.status, s.response, value)
    };
    let verdict = Verdict::of_status(status);
    let Some(path) = a.save else {
        return Ok(exit::of_verdict(verdict));
    };
    match response {
        Some(resp) if verdict == Verdict::Ok => {
            let (json_path, npz) = export::save_paths(&path);
            let ff = match sightline_front::reference::load(&cfg)? {
                Some(d) => sightline_front::reference::feedforward_section(&cfg, &d)?,
                None => None,
            };
            synth::save_controller_with_plan(&json_path, &cfg.system, &resp, value, ff)?;
            export::save_npz_beside(&json_path, &npz)?;
            if !json {
                println!(
                    "saved controller to {} (and {} for numpy / python-control)",
                    json_path.display(),
                    npz.display()
                );
            }
        }
        _ => eprintln!(
            "not saving {}: the synthesis did not end optimal",
            path.display()
        ),
    }
    Ok(exit::of_verdict(verdict))
}
