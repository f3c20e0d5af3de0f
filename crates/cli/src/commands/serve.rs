//! `sightline serve`: a saved controller over line-delimited JSON (see `sightline_serve`), and
//! `sightline bench --serve`.

use crate::commands::ss_file::{load_any, AnyController};
use crate::CliError;
use sightline_lti::StateSpace;
use sightline_serve::bench::{bench_serve, ServeBenchReport, ServeBenchSettings};
use sightline_serve::{serve_stdio, ServedController, Server};
use std::path::Path;

/// The served controller and its plant, from a controller file.
pub fn load_served(path: &Path) -> Result<(ServedController, StateSpace), CliError> {
    let any = load_any(path)?;
    let ctrl = match &any {
        AnyController::Fir(file) => ServedController::from_sparse(&file.state_space)
            .map_err(|e| CliError::invalid("state_space", format!("{}: {e}", path.display())))?,
        AnyController::StateSpace(file) => {
            let k = &file.controller;
            ServedController::from_dense(&k.ak, &k.bk, &k.ck, &k.dk)
                .map_err(|e| CliError::invalid("controller", format!("{}: {e}", path.display())))?
        }
    };
    let file = any;
    let ctrl = match file.feedforward() {
        // Validated on load; `validate` returns the plan.
        Some(ff) => {
            let plan = ff
                .validate(file.system())
                .map_err(|e| CliError::invalid(e.field, e.message))?;
            ctrl.with_plan(plan)
                .map_err(|e| CliError::invalid("feedforward", format!("{}: {e}", path.display())))?
        }
        None => ctrl,
    };
    if ctrl.p() != file.system().p() || ctrl.m() != file.system().m() {
        return Err(CliError::invalid(
            "state_space.dk",
            format!(
                "{}: the controller maps p = {} measurements to m = {} inputs, the stored plant has p = {}, m = {}",
                path.display(),
                ctrl.p(),
                ctrl.m(),
                file.system().p(),
                file.system().m()
            ),
        ));
    }
    Ok((ctrl, file.system().clone()))
}

/// Serve until the listener fails (TCP) or stdin closes (`--stdio`).
pub fn run(
    path: &Path,
    listen: Option<&str>,
    stdio: bool,
    cpu: Option<usize>,
) -> Result<(), CliError> {
    let (ctrl, _) = load_served(path)?;
    let what = format!(
        "{} (order {}, y of length {}, u of length {}{})",
        path.display(),
        ctrl.order(),
        ctrl.p(),
        ctrl.m(),
        ctrl.plan().map_or_else(String::new, |p| format!(
            "; two degrees of freedom: u = u_ff(k) + K(y - q)(k), plan of {} steps{}",
            p.len(),
            if p.period.is_some() {
                ", periodic"
            } else {
                ", last entry held"
            }
        ))
    );
    match (listen, stdio) {
        (Some(addr), false) => {
            let server = Server::bind(addr, ctrl)?;
            server.pin_connections(cpu);
            // stderr: stdout stays free for whoever wraps the server.
            eprintln!(
                "serving {what} on {} (one JSON object per line; SIGTERM or Ctrl-C stops after answering the requests received)",
                server.local_addr()
            );
            let stop = sightline_serve::server::stop_on_signals()?;
            server.run_until(stop)?;
            eprintln!("stopped");
            Ok(())
        }
        (None, true) => {
            eprintln!("serving {what} on stdin/stdout");
            serve_stdio(&ctrl)?;
            Ok(())
        }
        _ => Err(CliError::Usage(
            "give exactly one of --listen 127.0.0.1:PORT and --stdio".into(),
        )),
    }
}

/// `sightline bench --serve`.
pub fn bench(path: &Path, settings: &ServeBenchSettings) -> Result<ServeBenchReport, CliError> {
    let (ctrl, plant) = load_served(path)?;
    Ok(bench_serve(&ctrl, &plant, settings)?)
}

/// Markdown lines of a serve benchmark.
pub fn markdown(r: &ServeBenchReport) -> String {
    let mut s = format!(
        "controller order {}: one lock-step client {:.0} round-trip steps/s ({} steps, {} state checkpoints compared)\n",
        r.order, r.single.steps_per_second, r.single.steps, r.single.checkpoints
    );
    if !r.concurrent.is_empty() {
        let min = r.concurrent.iter().map(|c| c.steps).min().unwrap_or(0);
        s.push_str(&format!(
            "{} concurrent clients for {:.0} s: {} steps in total ({:.0} steps/s; fewest per client {}), every reply equal to the local run bit for bit: 0 lost, duplicated or reordered\n",
            r.concurrent.len(),
            r.settings.seconds,
            r.concurrent_steps,
            r.concurrent_steps_per_second,
            min
        ));
    }
    s
}

/// `sightline bench --serve FILE --soak SECONDS` (`bench serve --soak SECONDS`).
pub fn soak_command(
    path: &Path,
    seconds: f64,
    clients: usize,
    json: bool,
) -> Result<i32, CliError> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(CliError::Usage(format!(
            "--soak {seconds}: give a duration in seconds >= 0"
        )));
    }
    if clients == 0 {
        return Err(CliError::Usage(
            "--clients must be at least 1 for --soak".into(),
        ));
    }
    let (ctrl, plant) = load_served(path)?;
    let settings = sightline_serve::bench::SoakSettings {
        seconds,
        clients,
        ..Default::default()
    };
    let r = sightline_serve::bench::soak_serve(&ctrl, &plant, &settings)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r).expect("json"));
        return Ok(crate::exit::OK);
    }
    let kb = |v: Option<u64>| v.map_or("-".into(), |v| format!("{:.1} MB", v as f64 / 1024.0));
    let fd = |v: Option<usize>| v.map_or("-".into(), |v| v.to_string());
    println!(
        "soak of {:.0} s, controller order {}, {} clients: {} sessions (closed {}, garbage first {}, dropped mid-line {}, dropped mid-run {}), {} steps, {} mismatches",
        r.seconds,
        r.order,
        settings.clients,
        r.sessions,
        r.endings[0],
        r.endings[1],
        r.endings[2],
        r.endings[3],
        r.steps,
        r.mismatches
    );
    println!("| when | s | RSS | peak RSS | open descriptors | open connections |");
    println!("|---|---|---|---|---|---|");
    for (name, x) in [
        ("start", &r.start),
        ("first minute", &r.first_minute),
        ("end", &r.end),
        ("after the clients", &r.after),
    ] {
        println!(
            "| {name} | {:.0} | {} | {} | {} | {} |",
            x.at_seconds,
            kb(x.rss_kb),
            kb(x.peak_rss_kb),
            fd(x.open_fds),
            x.live_connections
        );
    }
    Ok(crate::exit::OK)
}
