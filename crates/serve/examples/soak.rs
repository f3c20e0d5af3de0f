//! The serve soak without a controller file: a seeded random stable controller of order
//! `ORDER` (spectral norm of `A_K` 0.9, `p = 2`, `m = 1`) and a stable two-state plant.
//! `sightline bench --serve CONTROLLER.json --soak SECONDS` runs the same soak on a saved
//! controller.
//!
//! ```sh
//! cargo run --release -p sightline-serve --example soak -- SECONDS [CLIENTS] [ORDER]
//! ```

use sightline_lti::{Mat, StateSpace};
use sightline_serve::bench::{soak_serve, SoakSettings};
use sightline_serve::ServedController;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, default: f64| {
        args.get(i)
            .map(|s| s.parse::<f64>().expect("a number"))
            .unwrap_or(default)
    };
    let (seconds, clients, order) = (arg(1, 60.0), arg(2, 8.0) as usize, arg(3, 200.0) as usize);
    // SplitMix64 entries in [-1, 1) (seeded; no dependency).
    let mut state = 12345u64;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut r = |rows, cols| Mat::from_fn(rows, cols, |_, _| next());
    let a = r(order, order);
    let a = &a * (0.9 / a.norm());
    let ctrl = ServedController::from_dense(&a, &r(order, 2), &r(1, order), &r(1, 2))
        .expect("a valid controller");
    let plant = StateSpace::new(
        Mat::from_row_slice(2, 2, &[0.9, 0.1, 0.0, 0.8]),
        Mat::from_row_slice(2, 1, &[0.0, 0.1]),
        Mat::identity(2, 2),
        None,
    )
    .expect("a valid plant");
    let settings = SoakSettings {
        seconds,
        clients,
        ..Default::default()
    };
    match soak_serve(&ctrl, &plant, &settings) {
        Ok(rep) => println!("{}", serde_json::to_string_pretty(&rep).expect("json")),
        Err(e) => {
            eprintln!("soak failed: {e}");
            std::process::exit(1);
        }
    }
}
