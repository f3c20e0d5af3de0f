//! Closed-loop step throughput (render + perceive + control + plant) of the 64 x 64 loop.
//!
//! ```sh
//! cargo run --release -p sightline-sim --example step_bench -- [THREADS] [ROLLOUTS] [STEPS]
//! ```
use sightline_sim::{bench_closed_loop, BenchSettings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let parse = |i: usize| args.get(i).and_then(|s| s.parse::<usize>().ok());
    let mut s = BenchSettings {
        threads: parse(1),
        ..BenchSettings::default()
    };
    if let Some(r) = parse(2) {
        s.rollouts = r;
    }
    if let Some(k) = parse(3) {
        s.steps = k;
    }
    match bench_closed_loop(&s) {
        Ok(r) => {
            println!(
                "closed loop: {} steps in {:.3} s on {} threads = {:.0} steps/s (image {}x{}, T = {})",
                r.steps, r.seconds, r.threads, r.steps_per_second, r.image.0, r.image.1, r.horizon
            );
            println!(
                "one thread: perception {:.0}/s (predict_separable: {:.0}/s), fast FIR step {:.0}/s, FirController step {:.0}/s",
                r.perception_per_second, r.predict_separable_per_second, r.fast_fir_per_second, r.fir_controller_per_second
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
