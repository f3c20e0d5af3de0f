//! `sightline_sim::sweep`: a sharded sweep merged gives the same cells.csv as one run, byte for
//! byte, and the outputs are complete.

use sightline_sim::sweep::{merge, run_sweep, Shard, SweepFile, SweepPlan};
use sightline_sim::SyntheticConfig;

/// A small, fast experiment: 16 x 16 images, short horizon, few rollouts, fixed-bound designs.
fn small_base() -> SyntheticConfig {
    let text = include_str!("fixtures/small-synthetic.toml");
    SyntheticConfig::from_toml_str(text).unwrap()
}

#[test]
fn shards_merge_to_the_same_cells_csv_as_one_run() {
    let file: SweepFile = toml::from_str(
        "[[axes]]\nname = \"camera.sigma\"\nvalues = [0.5, 0.7]\n\
         [[axes]]\nname = \"reference.speed\"\nvalues = [0.5]",
    )
    .unwrap();
    let plan = SweepPlan::from_parts(file, small_base()).unwrap();
    assert_eq!(plan.cells.len(), 2);
    let tmp = tempfile::tempdir().unwrap();
    let all = tmp.path().join("all");
    let one = run_sweep(&plan, None, &all, false, vec![]).unwrap();
    assert_eq!(one.cells, 2);
    assert_eq!(one.rows.len(), 8);
    let s1 = tmp.path().join("s1");
    let s2 = tmp.path().join("s2");
    let a = run_sweep(
        &plan,
        Some(Shard::parse("1/2").unwrap()),
        &s1,
        false,
        vec![],
    )
    .unwrap();
    let b = run_sweep(
        &plan,
        Some(Shard::parse("2/2").unwrap()),
        &s2,
        false,
        vec![],
    )
    .unwrap();
    assert_eq!((a.cells, b.cells), (1, 1));
    let merged = tmp.path().join("merged");
    // Inputs in either order.
    merge(&[s2.clone(), s1.clone()], &merged, false, vec![]).unwrap();
    let want = std::fs::read(all.join("cells.csv")).unwrap();
    let got = std::fs::read(merged.join("cells.csv")).unwrap();
    assert_eq!(
        String::from_utf8_lossy(&got),
        String::from_utf8_lossy(&want)
    );
    for f in [
        "sweep.json",
        "manifest.json",
        "robust_certified.png",
        "robust_certified.svg",
        "nominal_fails.png",
        "nominal_fails.svg",
        "regimes.png",
        "regimes.svg",
    ] {
        assert!(merged.join(f).exists(), "{f}");
        assert!(all.join(f).exists(), "{f}");
    }
    // Overlapping inputs are refused, and an existing output is protected without --force.
    assert!(merge(
        &[s1.clone(), all.clone()],
        &tmp.path().join("bad"),
        false,
        vec![]
    )
    .is_err());
    assert!(run_sweep(&plan, None, &all, false, vec![]).is_err());
}
