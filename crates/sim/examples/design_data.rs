//! Writes the example inputs of `sightline design` (`examples/design/`): TRAIN.npz, SAMPLES.npz,
//! REF.csv and SYSTEM.toml from the synthetic camera and ridge map of `reproduce synthetic`
//! (`sightline_sim::design_data`), for the config `examples/design/synthetic.toml`.
//!
//! ```sh
//! cargo run --release -p sightline-sim --example design_data -- examples/design
//! ```
//!
//! Samples: the lattice of spacing `r/m` in the ball of radius `r` around every training
//! position, `r = 0.75` (the largest radius candidate) and `m = 2`, so every candidate radius
//! finds lattice points in its balls (a coarse cover, kept small for the repository).

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir =
        std::path::PathBuf::from(args.get(1).map(String::as_str).unwrap_or("examples/design"));
    let text = std::fs::read_to_string(dir.join("synthetic.toml")).expect("read synthetic.toml");
    let cfg = sightline_sim::SyntheticConfig::from_toml_str(&text).expect("valid config");
    let (data, _) =
        sightline_sim::design_data::synthetic_design_data(&cfg, 0.75, 2).expect("design data");
    data.write_files(&dir, &cfg).expect("write files");
    println!(
        "wrote {} training points, {} samples, {} waypoints to {}",
        data.states.len(),
        data.centers.len(),
        data.reference.len(),
        dir.display()
    );
}
