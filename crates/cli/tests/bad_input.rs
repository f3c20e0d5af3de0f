//! Bad input to `sightline synth`: every case must exit with code 2 (README, "Exit codes"), say
//! on stderr which field is wrong and what shape or range is expected, never panic, and leave
//! nothing behind for `--save` (no controller file, no temporary file).
//!
//! The cases are tables: add a row to add a case. Assertions use stable substrings (field paths
//! such as `system.b`, `cost.r`, `synthesis.horizon`, and the expected shape or range), not
//! whole messages.

mod common;

use common::{entries, sightline, tempdir};

/// A valid config with distinct dimensions so that shape messages are unambiguous:
/// `n = 3` states (triple integrator), `m = 2` inputs, `p = 1` output, `n_w = 3`.
/// Every case below changes one line or adds one.
const BASE: &str = r#"[system]
a = [[1.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]
b = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
c = [[1.0, 0.0, 0.0]]
h = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

[cost]
q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
r = [[1.0, 0.0], [0.0, 1.0]]

[noise]
eps_w = 1.0
eps_e = 1.0

[synthesis]
objective = "l1"
horizon = 10
feedthrough = false

[solver]
max_iter = 200
"#;

/// `BASE` with the line starting `key =` replaced by `line` (panics if there is no such line,
/// so a typo in a case cannot silently test the valid config).
fn with(key: &str, line: &str) -> String {
    let prefix = format!("{key} =");
    let mut found = false;
    let out: Vec<String> = BASE
        .lines()
        .map(|l| {
            if l.starts_with(&prefix) {
                found = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(found, "BASE has no line `{key} = ...`");
    out.join("\n") + "\n"
}

/// `BASE` with `line` inserted right after the header `[table]` (or at the top for `""`).
fn insert(table: &str, line: &str) -> String {
    if table.is_empty() {
        return format!("{line}\n{BASE}");
    }
    let header = format!("[{table}]\n");
    assert!(BASE.contains(&header), "BASE has no table [{table}]");
    BASE.replacen(&header, &format!("{header}{line}\n"), 1)
}

/// `BASE` without the line starting `key =`.
fn without(key: &str) -> String {
    let prefix = format!("{key} =");
    assert!(BASE.lines().any(|l| l.starts_with(&prefix)), "no `{key}`");
    BASE.lines()
        .filter(|l| !l.starts_with(&prefix))
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// `BASE` without the table `[name]` and its keys.
fn without_table(name: &str) -> String {
    let header = format!("[{name}]");
    let mut skipping = false;
    let mut out = Vec::new();
    for l in BASE.lines() {
        if l.starts_with('[') {
            skipping = l == header;
        }
        if !skipping {
            out.push(l);
        }
    }
    assert_ne!(out.len(), BASE.lines().count(), "no table [{name}]");
    out.join("\n") + "\n"
}

/// One bad config: a name, the TOML text, substrings stderr must contain.
struct Case {
    name: String,
    toml: String,
    expect: Vec<String>,
}

fn case(name: impl Into<String>, toml: String, expect: &[&str]) -> Case {
    Case {
        name: name.into(),
        toml,
        expect: expect.iter().map(|s| s.to_string()).collect(),
    }
}

/// The six matrices of the config: (TOML key, field path).
const MATRICES: &[(&str, &str)] = &[
    ("a", "system.a"),
    ("b", "system.b"),
    ("c", "system.c"),
    ("h", "system.h"),
    ("q", "cost.q"),
    ("r", "cost.r"),
];

/// The value of `key` in `BASE` (text after `key = `).
fn base_value(key: &str) -> &'static str {
    let prefix = format!("{key} = ");
    BASE.lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("no `{key}` in BASE"))
}

fn config_cases() -> Vec<Case> {
    let mut cases = Vec::new();

    // NaN / +-Inf in each matrix, in the first and in the last entry.
    for &(key, field) in MATRICES {
        let value = base_value(key);
        for lit in ["nan", "inf", "-inf", "+nan"] {
            let first = value.replacen("1.0", lit, 1);
            assert_ne!(first, value);
            cases.push(case(
                format!("{field} entry {lit}"),
                with(key, &format!("{key} = {first}")),
                &[field, "finite"],
            ));
            let cut = value.rfind(|c: char| c.is_ascii_digit()).unwrap();
            let last = format!("{}{lit}{}", &value[..cut - 2], &value[cut + 1..]);
            cases.push(case(
                format!("{field} last entry {lit}"),
                with(key, &format!("{key} = {last}")),
                &[field, "finite"],
            ));
        }
    }

    // Shapes.
    let shapes: &[(&str, &str, &str, &[&str])] = &[
        (
            "A not square",
            "a",
            "a = [[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]",
            &["system.a", "square"],
        ),
        (
            "A not square (wide)",
            "a",
            "a = [[1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]]",
            &["system.a", "square"],
        ),
        ("A empty", "a", "a = []", &["system.a", "empty"]),
        ("A empty row", "a", "a = [[]]", &["system.a", "empty"]),
        (
            "B too few rows",
            "b",
            "b = [[0.0, 0.0], [1.0, 0.0]]",
            &["system.b", "3"],
        ),
        (
            "B too many rows",
            "b",
            "b = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]",
            &["system.b", "3"],
        ),
        ("B empty", "b", "b = []", &["system.b", "empty"]),
        (
            "C wrong columns",
            "c",
            "c = [[1.0, 0.0]]",
            &["system.c", "3"],
        ),
        // A TOML type error: named by the quoted line and column, not by the path `system.c`.
        (
            "C a flat vector",
            "c",
            "c = [1.0, 0.0, 0.0]",
            &["c = [1.0", "sequence"],
        ),
        (
            "H wrong rows",
            "h",
            "h = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
            &["system.h", "3"],
        ),
        (
            "Q wrong shape",
            "q",
            "q = [[1.0, 0.0], [0.0, 1.0]]",
            &["cost.q", "3x3"],
        ),
        (
            "Q not square",
            "q",
            "q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
            &["cost.q", "3x3"],
        ),
        ("R wrong shape", "r", "r = [[1.0]]", &["cost.r", "2x2"]),
        (
            "R too big",
            "r",
            "r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            &["cost.r", "2x2"],
        ),
        ("R a scalar", "r", "r = 1.0", &["r"]),
    ];
    for &(name, key, line, expect) in shapes {
        cases.push(case(name, with(key, line), expect));
    }

    // Ragged rows in each matrix: drop the last entry of the first row (or, for a one-row
    // matrix, add a short second row).
    for &(key, field) in MATRICES {
        let value = base_value(key);
        let first_row_end = value.find(']').unwrap();
        let ragged = if value[first_row_end..].starts_with("]]") {
            format!("{}, [1.0]]", &value[..value.len() - 1])
        } else {
            let cut = value[..first_row_end].rfind(", ").unwrap();
            format!("{}{}", &value[..cut], &value[first_row_end..])
        };
        cases.push(case(
            format!("{field} ragged"),
            with(key, &format!("{key} = {ragged}")),
            &[field, "length"],
        ));
    }

    // Symmetry and definiteness of the weights.
    let weights: &[(&str, &str, &str, &[&str])] = &[
        (
            "Q not symmetric",
            "q",
            "q = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            &["cost.q", "symmetric"],
        ),
        (
            "Q not PSD",
            "q",
            "q = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]",
            &["cost.q", "semidefinite"],
        ),
        (
            "Q symmetric but indefinite",
            "q",
            "q = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            &["cost.q", "semidefinite"],
        ),
        (
            "R not symmetric",
            "r",
            "r = [[1.0, 0.5], [0.0, 1.0]]",
            &["cost.r", "symmetric"],
        ),
        (
            "R zero",
            "r",
            "r = [[0.0, 0.0], [0.0, 0.0]]",
            &["cost.r", "definite"],
        ),
        (
            "R singular",
            "r",
            "r = [[1.0, 0.0], [0.0, 0.0]]",
            &["cost.r", "definite"],
        ),
        (
            "R negative",
            "r",
            "r = [[1.0, 0.0], [0.0, -1.0]]",
            &["cost.r", "definite"],
        ),
    ];
    for &(name, key, line, expect) in weights {
        cases.push(case(name, with(key, line), expect));
    }

    // Scalars.
    let scalars: &[(&str, &str, &str, &[&str])] = &[
        (
            "horizon 0",
            "horizon",
            "horizon = 0",
            &["synthesis.horizon", ">= 1"],
        ),
        ("horizon negative", "horizon", "horizon = -1", &["horizon"]),
        ("horizon a float", "horizon", "horizon = 10.5", &["horizon"]),
        (
            "horizon a string",
            "horizon",
            "horizon = \"10\"",
            &["horizon"],
        ),
        (
            "eps_w negative",
            "eps_w",
            "eps_w = -1.0",
            &["noise.eps_w", ">= 0"],
        ),
        (
            "eps_e negative",
            "eps_e",
            "eps_e = -0.5",
            &["noise.eps_e", ">= 0"],
        ),
        (
            "eps_w NaN",
            "eps_w",
            "eps_w = nan",
            &["noise.eps_w", "finite"],
        ),
        (
            "eps_e Inf",
            "eps_e",
            "eps_e = inf",
            &["noise.eps_e", "finite"],
        ),
        ("eps_w a string", "eps_w", "eps_w = \"1\"", &["eps_w"]),
        (
            "objective unknown",
            "objective",
            "objective = \"l2\"",
            &["l2", "h2", "l1"],
        ),
        (
            "feedthrough not a bool",
            "feedthrough",
            "feedthrough = 1",
            &["feedthrough"],
        ),
        (
            "max_iter 0",
            "max_iter",
            "max_iter = 0",
            &["max_iter", ">= 1"],
        ),
    ];
    for &(name, key, line, expect) in scalars {
        cases.push(case(name, with(key, line), expect));
    }
    for (name, line, expect) in [
        (
            "phi_xe_l1_max negative",
            "phi_xe_l1_max = -1.0",
            &["synthesis.phi_xe_l1_max", "> 0"][..],
        ),
        (
            "phi_xe_l1_max zero",
            "phi_xe_l1_max = 0.0",
            &["synthesis.phi_xe_l1_max", "> 0"],
        ),
        (
            "phi_xe_l1_max NaN",
            "phi_xe_l1_max = nan",
            &["synthesis.phi_xe_l1_max", "finite"],
        ),
    ] {
        cases.push(case(name, insert("synthesis", line), expect));
    }
    for (name, line, expect) in [
        ("tolerance negative", "tolerance = -1.0", &["tolerance"][..]),
        ("tolerance NaN", "tolerance = nan", &["tolerance"]),
        ("tolerance 1", "tolerance = 1.0", &["tolerance"]),
        (
            "verify_tolerance NaN",
            "verify_tolerance = nan",
            &["verify_tolerance"],
        ),
        ("time_limit negative", "time_limit = -1.0", &["time_limit"]),
    ] {
        cases.push(case(name, insert("solver", line), expect));
    }

    // Unknown keys (typos) at top level and inside each table; the message names the typo and
    // lists the keys that are accepted.
    for (table, line, expect) in [
        ("", "horizn = 10", &["horizn", "synthesis"][..]),
        ("system", "hh = [[1.0]]", &["hh", "`h`"]),
        ("cost", "rr = [[1.0]]", &["rr", "`r`"]),
        ("noise", "eps_ww = 1.0", &["eps_ww", "eps_w"]),
        ("synthesis", "horizn = 10", &["horizn", "horizon"]),
        ("solver", "max_iters = 10", &["max_iters", "max_iter"]),
    ] {
        let place = if table.is_empty() { "top level" } else { table };
        cases.push(case(
            format!("unknown key in {place}"),
            insert(table, line),
            expect,
        ));
    }
    cases.push(case(
        "unknown table",
        format!("{BASE}\n[synthesys]\nhorizon = 10\n"),
        &["synthesys", "synthesis"],
    ));
    cases.push(case(
        "unknown key in robust",
        without_table("noise")
            + "\n[robust]\nslop = 0.25\nr0 = 0.05\nradius = 1.0\ndelta_ref = 0.01\nr_ref = 0.05\n",
        &["slop", "slope"],
    ));

    // Missing required tables and keys.
    cases.push(case(
        "missing [system]",
        without_table("system"),
        &["missing", "system"],
    ));
    cases.push(case(
        "missing [cost]",
        without_table("cost"),
        &["missing", "cost"],
    ));
    for key in ["a", "b", "c", "q", "r"] {
        let quoted = format!("`{key}`");
        cases.push(case(
            format!("missing key {key}"),
            without(key),
            &["missing", &quoted],
        ));
    }
    cases.push(case("empty file", String::new(), &["missing", "system"]));
    cases.push(case(
        "not TOML",
        "[system\na = [[1.0".into(),
        &["cfg.toml", "parse"],
    ));
    cases.push(case(
        "duplicate key",
        insert("synthesis", "horizon = 20"),
        &["horizon"],
    ));
    cases
}

/// Checks one run that must be refused as bad input; returns a description of what is wrong.
fn check_refused(
    name: &str,
    dir: &std::path::Path,
    args: &[&str],
    expect: &[impl AsRef<str>],
    files_before: &[String],
) -> Option<String> {
    let run = sightline(dir, args);
    let mut problems = Vec::new();
    if run.code != Some(2) {
        problems.push(format!("exit code {:?}, expected 2", run.code));
    }
    if run.stderr.contains("panicked") {
        problems.push("panicked".into());
    }
    if run.stderr.trim().is_empty() {
        problems.push("nothing on stderr".into());
    }
    for s in expect {
        let s = s.as_ref();
        if !run.stderr.contains(s) {
            problems.push(format!("stderr lacks `{s}`"));
        }
    }
    let after = entries(dir);
    if after != files_before {
        problems.push(format!("directory changed: {files_before:?} -> {after:?}"));
    }
    (!problems.is_empty()).then(|| {
        format!(
            "[{name}] {}\n    args {args:?}\n    stdout: {}\n    stderr: {}",
            problems.join("; "),
            run.stdout.trim(),
            run.stderr.trim().replace('\n', "\n            ")
        )
    })
}

/// The valid base config must run, or every case below would pass for the wrong reason.
#[test]
fn base_config_is_valid() {
    let dir = tempdir();
    std::fs::write(dir.path().join("cfg.toml"), BASE).unwrap();
    let run = sightline(dir.path(), &["synth", "cfg.toml", "--save", "out.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    assert_eq!(entries(dir.path()), ["cfg.toml", "out.json", "out.npz"]);
}

#[test]
fn bad_configs_exit_2_with_a_precise_message_and_write_nothing() {
    let cases = config_cases();
    let mut names = std::collections::HashSet::new();
    for c in &cases {
        assert!(
            names.insert(c.name.clone()),
            "duplicate case name {}",
            c.name
        );
    }
    let mut failures = Vec::new();
    for c in &cases {
        let dir = tempdir();
        std::fs::write(dir.path().join("cfg.toml"), &c.toml).unwrap();
        let before = entries(dir.path());
        if let Some(f) = check_refused(
            &c.name,
            dir.path(),
            &["synth", "cfg.toml", "--save", "out.json"],
            &c.expect,
            &before,
        ) {
            failures.push(f);
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} bad configs were not refused properly:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// Bad invocations: (name, args, expected substrings of stderr). Run in a directory holding a
/// valid `cfg.toml` and a non-TOML `junk.toml`.
const CLI_CASES: &[(&str, &[&str], &[&str])] = &[
    (
        "config file does not exist",
        &["synth", "nope.toml", "--save", "out.json"],
        &["nope.toml", "cannot read"],
    ),
    (
        "config is a directory",
        &["synth", ".", "--save", "out.json"],
        &["cannot read"],
    ),
    (
        "config does not parse",
        &["synth", "junk.toml", "--save", "out.json"],
        &["junk.toml", "parse"],
    ),
    (
        "unknown preset",
        &["synth", "--preset", "paper-waypont", "--save", "out.json"],
        &["paper-waypont", "paper-waypoint"],
    ),
    (
        "both CONFIG and --preset",
        &[
            "synth",
            "cfg.toml",
            "--preset",
            "paper-waypoint",
            "--save",
            "out.json",
        ],
        &["--preset"],
    ),
    (
        "neither CONFIG nor --preset",
        &["synth", "--save", "out.json"],
        &["--preset"],
    ),
    ("neither, no flags", &["synth"], &["--preset"]),
    (
        "--save without a path",
        &["synth", "cfg.toml", "--save"],
        &["--save"],
    ),
    (
        "unknown flag",
        &["synth", "cfg.toml", "--jsn", "--save", "out.json"],
        &["--jsn"],
    ),
    ("unknown subcommand", &["synht", "cfg.toml"], &["synht"]),
    ("no subcommand", &[], &["Usage"]),
    (
        "presets: unknown name",
        &["presets", "nope"],
        &["nope", "paper-waypoint"],
    ),
];

#[test]
fn bad_invocations_exit_2_and_write_nothing() {
    let mut failures = Vec::new();
    for &(name, args, expect) in CLI_CASES {
        let dir = tempdir();
        std::fs::write(dir.path().join("cfg.toml"), BASE).unwrap();
        std::fs::write(dir.path().join("junk.toml"), "[system\na = [[1.0").unwrap();
        let before = entries(dir.path());
        if let Some(f) = check_refused(name, dir.path(), args, expect, &before) {
            failures.push(f);
        }
    }
    assert!(
        failures.is_empty(),
        "{} bad invocations were not refused properly:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// A bad config must not clobber an existing file at the `--save` path.
#[test]
fn bad_config_leaves_existing_save_target_untouched() {
    let dir = tempdir();
    std::fs::write(dir.path().join("cfg.toml"), with("r", "r = [[0.0]]")).unwrap();
    std::fs::write(dir.path().join("out.json"), "keep me").unwrap();
    let run = sightline(dir.path(), &["synth", "cfg.toml", "--save", "out.json"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert_eq!(entries(dir.path()), ["cfg.toml", "out.json"]);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("out.json")).unwrap(),
        "keep me"
    );
}

// Known problems (see the report; un-ignore when fixed).

/// `horizon = 9223372036854775807` passes validation and the program builder panics with
/// "capacity overflow" (exit 101) in `sightline_sls::program::build`; `horizon = 100000000`
/// aborts on a failed multi-GB allocation (exit 134). A horizon whose program cannot be
/// allocated should be refused up front with exit 2 naming `synthesis.horizon`. (Only the
/// overflowing value is run here: it fails before allocating anything.)
#[test]
fn huge_horizon_is_refused_without_panicking() {
    let dir = tempdir();
    std::fs::write(
        dir.path().join("cfg.toml"),
        with("horizon", "horizon = 9223372036854775807"),
    )
    .unwrap();
    let before = entries(dir.path());
    if let Some(f) = check_refused(
        "huge horizon",
        dir.path(),
        &["synth", "cfg.toml", "--save", "out.json"],
        &["synthesis.horizon"],
        &before,
    ) {
        panic!("{f}");
    }
}

/// Solver settings are validated (exit 2) but the message names the key without its table
/// (`tolerance = -1 is invalid`), unlike every other field (`invalid synthesis.horizon: ...`).
#[test]
fn solver_errors_name_the_table() {
    let dir = tempdir();
    std::fs::write(
        dir.path().join("cfg.toml"),
        insert("solver", "tolerance = -1.0"),
    )
    .unwrap();
    let before = entries(dir.path());
    if let Some(f) = check_refused(
        "solver.tolerance",
        dir.path(),
        &["synth", "cfg.toml", "--save", "out.json"],
        &["solver.tolerance"],
        &before,
    ) {
        panic!("{f}");
    }
}
