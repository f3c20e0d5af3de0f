//! Property tests of the sweep: shards partition the cells, and a cell's results do not depend
//! on the number of threads, for any seed.

use proptest::prelude::*;
use sightline_sim::sweep::{run_cell, Shard, SweepFile, SweepPlan};
use sightline_sim::SyntheticConfig;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn shards_partition_the_cells(cells in 1usize..400, count in 1usize..24) {
        let shards: Vec<Shard> = (1..=count)
            .map(|i| Shard::parse(&format!("{i}/{count}")).unwrap())
            .collect();
        let mut sizes = vec![0usize; count];
        for c in 0..cells {
            let owners: Vec<usize> = (0..count).filter(|&k| shards[k].contains(c)).collect();
            prop_assert_eq!(owners.len(), 1, "cell {} has owners {:?}", c, owners);
            sizes[owners[0]] += 1;
        }
        // Balanced: shard sizes differ by at most one.
        let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        prop_assert!(hi - lo <= 1, "sizes {:?}", sizes);
    }
}

/// The small experiment of tests/sweep.rs with the given seed.
fn small(seed: u64) -> SyntheticConfig {
    let text = format!(
        r#"
        seed = {seed}
        [camera]
        width = 16
        height = 16
        sigma = 0.6
        [reference]
        period = 60
        [training]
        trajectories = 2
        validation_trajectories = 1
        holdout_trajectories = 1
        steps = 60
        lambdas = [1e-3]
        [error_model]
        radius_candidates = [0.3]
        grid_points_per_axis = 4
        max_slope_points = 20
        test_points = 0
        [synthesis]
        horizon = 15
        [synthesis.fixed_bound]
        [rollouts]
        count = 6
        steps = 40
    "#
    );
    SyntheticConfig::from_toml_str(&text).unwrap()
}

proptest! {
    // Each case runs the experiment twice: keep the count small.
    #![proptest_config(ProptestConfig::with_cases(3))]

    #[test]
    fn results_do_not_depend_on_the_thread_count(seed in 0u64..1_000_000) {
        let file: SweepFile =
            toml::from_str("[[axes]]\nname = \"camera.sigma\"\nvalues = [0.6]\n").unwrap();
        let plan = SweepPlan::from_parts(file, small(seed)).unwrap();
        let cell = &plan.cells[0];
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run_cell(cell, plan.fail_distance).unwrap())
        };
        let one = on(1);
        let three = on(3);
        prop_assert_eq!(format!("{one:?}"), format!("{three:?}"));
    }
}
