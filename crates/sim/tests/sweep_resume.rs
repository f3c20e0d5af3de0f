//! `--resume` of a sweep: a run interrupted after 0, some or all cells (and with a cell file
//! cut short by the kill) and then resumed gives the same outputs, byte for byte, as an
//! uninterrupted run; finished cells are kept, not recomputed; partial directories are refused
//! without `--resume`.

use sightline_sim::sweep::{run_sweep, run_sweep_resumable, SweepFile, SweepPlan, CELLS_DIR};
use sightline_sim::SyntheticConfig;
use std::path::Path;

/// A small, fast experiment (as in tests/sweep.rs).
fn small_base() -> SyntheticConfig {
    let text = include_str!("fixtures/small-synthetic.toml");
    SyntheticConfig::from_toml_str(text).unwrap()
}

fn plan(values: &str) -> SweepPlan {
    let file: SweepFile = toml::from_str(&format!(
        "[[axes]]\nname = \"camera.sigma\"\nvalues = {values}\n"
    ))
    .unwrap();
    SweepPlan::from_parts(file, small_base()).unwrap()
}

/// Every file under `dir` except the manifest (which records times), relative path and bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "manifest.json" {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_sweep_interrupted_after_0_some_or_all_cells_resumes_to_the_same_bytes() {
    let plan = plan("[0.5, 0.6, 0.7]");
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let full = run_sweep(&plan, None, &reference, false, vec![]).unwrap();
    assert_eq!((full.computed, full.kept, full.discarded), (3, 0, 0));
    let want = files(&reference);
    assert!(want.iter().any(|(f, _)| f == "cells.csv"));
    assert_eq!(
        want.iter()
            .filter(|(f, _)| f.starts_with(CELLS_DIR) && f.ends_with(".json"))
            .count(),
        4,
        "three cell files and the sweep marker"
    );
    let cells = reference.join(CELLS_DIR);
    for finished in [0usize, 1, 3] {
        // The state a kill leaves: the marker, `finished` cell files, the temporary file of a
        // cell being written (cut short), and no outputs.
        let out = tmp.path().join(format!("killed-after-{finished}"));
        let part = out.join(CELLS_DIR);
        std::fs::create_dir_all(&part).unwrap();
        std::fs::copy(cells.join("sweep.json"), part.join("sweep.json")).unwrap();
        for i in 0..finished {
            let name = format!("cell-{i:06}.json");
            std::fs::copy(cells.join(&name), part.join(&name)).unwrap();
        }
        let half = std::fs::read(cells.join("cell-000002.json")).unwrap();
        std::fs::write(
            part.join(".cell-000002.tmp-k1ll3d.json"),
            &half[..half.len() / 2],
        )
        .unwrap();
        // Without --resume (and without --force) the partial directory is refused.
        assert!(run_sweep(&plan, None, &out, false, vec![]).is_err());
        let o = run_sweep_resumable(&plan, None, &out, false, true, vec![]).unwrap();
        assert_eq!(o.kept, finished, "finished cells are kept");
        assert_eq!(o.computed, 3 - finished, "only the others are computed");
        assert_eq!(o.discarded, 1, "the half-written cell is discarded");
        // Rows hold NaN (not certified): compare their text.
        assert_eq!(format!("{:?}", o.rows), format!("{:?}", full.rows));
        let got = files(&out);
        assert_eq!(
            got.iter().map(|(f, _)| f).collect::<Vec<_>>(),
            want.iter().map(|(f, _)| f).collect::<Vec<_>>()
        );
        for ((f, a), (_, b)) in got.iter().zip(&want) {
            assert!(a == b, "{f} differs from the uninterrupted run");
        }
        assert!(out.join("manifest.json").exists());
    }
}

#[test]
fn a_corrupt_cell_is_recomputed_and_a_different_sweep_is_refused() {
    let plan3 = plan("[0.5, 0.6]");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    run_sweep(&plan3, None, &out, false, vec![]).unwrap();
    let want = std::fs::read(out.join("cells.csv")).unwrap();
    // A finished run resumed: nothing recomputed.
    let o = run_sweep_resumable(&plan3, None, &out, false, true, vec![]).unwrap();
    assert_eq!((o.kept, o.computed), (2, 0));
    // One cell file tampered with (a digit of its rows changed, hash left): recomputed.
    let p = out.join(CELLS_DIR).join("cell-000001.json");
    let text = std::fs::read_to_string(&p).unwrap();
    let at = text.find("\"1,").expect("a row of cell 1") + 3;
    let mut bytes = text.into_bytes();
    bytes[at] = if bytes[at] == b'9' { b'8' } else { b'9' };
    std::fs::write(&p, bytes).unwrap();
    let o = run_sweep_resumable(&plan3, None, &out, false, true, vec![]).unwrap();
    assert_eq!((o.kept, o.computed, o.discarded), (1, 1, 1));
    assert_eq!(std::fs::read(out.join("cells.csv")).unwrap(), want);
    // Another sweep cannot resume this directory.
    let other = plan("[0.5, 0.65]");
    assert!(run_sweep_resumable(&other, None, &out, false, true, vec![]).is_err());
    // --force starts over.
    let o = run_sweep_resumable(&plan3, None, &out, true, false, vec![]).unwrap();
    assert_eq!((o.kept, o.computed), (0, 2));
    assert_eq!(std::fs::read(out.join("cells.csv")).unwrap(), want);
}
