//! `bench` as subcommands: the modes exclude each other (exit 2, naming both), the subcommands
//! take the same validated options as the mode flags.

use std::process::Command;

fn sightline(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(args)
        .output()
        .expect("run sightline");
    (
        out.status.code().expect("exit code"),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn two_modes_at_once_are_refused_with_exit_2() {
    for (args, a, b) in [
        (vec!["bench", "--cnn", "--vo"], "--cnn", "--vo"),
        (vec!["bench", "--render", "--audit"], "--render", "--audit"),
        (
            vec!["bench", "--regimes", "--closed-loop"],
            "--regimes",
            "--closed-loop",
        ),
    ] {
        let (code, err) = sightline(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(a) && err.contains(b), "{args:?}: {err}");
    }
}

#[test]
fn a_subcommand_with_a_mode_flag_is_refused_with_exit_2() {
    let (code, err) = sightline(&["bench", "--vo", "render"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not both"), "{err}");
}

#[test]
fn subcommands_validate_as_the_mode_flags_do() {
    // The same checks, reached through the subcommand and through the flag (before any work).
    for args in [
        vec!["bench", "render", "--frames", "10"],
        vec!["bench", "--render", "--frames", "10"],
    ] {
        let (code, err) = sightline(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("--frames"), "{args:?}: {err}");
    }
    for args in [
        vec!["bench", "vo", "--queries", "0"],
        vec!["bench", "--vo", "--vo-queries", "0"],
    ] {
        let (code, err) = sightline(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("at least 1"), "{args:?}: {err}");
    }
    let (code, err) = sightline(&["bench", "audit", "--runs", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--runs"), "{err}");
}
