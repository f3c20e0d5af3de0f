//! The front door's contract: typed requests parse as the command line's flags did, every
//! error says its kind, every synthesis status has its verdict.

use sightline_front::design::{parse_objective, Radius};
use sightline_front::spec::{certificate_spec, ModelArgs};
use sightline_front::{config::Config, presets, synth, Error, ErrorKind, Verdict};
use sightline_robust::synthesis::RobustObjective;
use sightline_sls::SynthesisStatus;

#[test]
fn radius_parses_auto_and_numbers_and_names_the_flag_otherwise() {
    assert_eq!("auto".parse::<Radius>().unwrap(), Radius::Auto);
    assert_eq!("0.25".parse::<Radius>().unwrap(), Radius::Given(0.25));
    // A negative number parses; the design rejects it before any work (it is not a radius).
    assert_eq!("-1".parse::<Radius>().unwrap(), Radius::Given(-1.0));
    let e = "big".parse::<Radius>().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    let text = e.to_string();
    assert!(text.contains("--radius") && text.contains("big"), "{text}");
    assert_eq!(Radius::default(), Radius::Auto);
    assert_eq!(serde_json::to_value(Radius::Auto).unwrap(), "auto");
    assert_eq!(serde_json::to_value(Radius::Given(0.5)).unwrap(), 0.5);
}

#[test]
fn objective_names_are_those_of_the_flag() {
    assert_eq!(parse_objective("l1").unwrap(), RobustObjective::L1);
    assert_eq!(parse_objective("lqg").unwrap(), RobustObjective::H2);
    assert_eq!(parse_objective("h2").unwrap(), RobustObjective::H2);
    let e = parse_objective("l2").unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    assert!(e.to_string().contains("--objective l2"), "{e}");
}

#[test]
fn every_synthesis_status_has_its_verdict() {
    assert_eq!(Verdict::of_status(SynthesisStatus::Optimal), Verdict::Ok);
    assert_eq!(
        Verdict::of_status(SynthesisStatus::Infeasible),
        Verdict::Infeasible
    );
    assert_eq!(
        Verdict::of_status(SynthesisStatus::Unbounded),
        Verdict::Infeasible
    );
    for s in [
        SynthesisStatus::Inaccurate,
        SynthesisStatus::IterationLimit,
        SynthesisStatus::NumericalError,
    ] {
        assert_eq!(Verdict::of_status(s), Verdict::NotSolved, "{s}");
    }
}

#[test]
fn errors_say_their_kind() {
    let write = Error::Write {
        path: "x".into(),
        source: std::io::Error::other("disk full"),
    };
    assert_eq!(write.kind(), ErrorKind::Io);
    let read = Error::Read {
        path: "x".into(),
        source: std::io::Error::from(std::io::ErrorKind::NotFound),
    };
    assert_eq!(read.kind(), ErrorKind::BadInput);
    assert_eq!(
        Error::invalid("system.a", "not square").kind(),
        ErrorKind::BadInput
    );
    assert_eq!(Error::Usage("x".into()).kind(), ErrorKind::BadInput);
    let nc = Error::NotCertified { reason: "x".into() };
    assert_eq!(nc.kind(), ErrorKind::NotCertified);
    // An output directory that cannot be written is I/O, however deep the layer it came from.
    let deep = Error::Sim(sightline_sim::SimError::Report(
        sightline_report::ReportError::Io {
            op: "create",
            path: "out".into(),
            source: std::io::Error::other("read-only"),
        },
    ));
    assert_eq!(deep.kind(), ErrorKind::Io);
}

#[test]
fn a_missing_model_value_is_bad_input_naming_the_flag() {
    let model = ModelArgs {
        slope: None,
        r0: Some(0.05),
        radius: Some(1.0),
        delta_ref: Some(0.01),
        r_ref: Some(0.05),
        tracking_states: None,
    };
    let e = certificate_spec(None, &model, None).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    assert!(e.to_string().contains("--slope"), "{e}");
}

/// A controller saved and read back through the front door keeps its response, and a
/// file that is not a controller is bad input naming the file.
#[test]
fn controller_file_round_trip_and_bad_file() {
    let mut cfg = Config::from_toml(presets::preset("paper-waypoint").unwrap(), "preset").unwrap();
    cfg.synthesis.horizon = 10;
    let (s, rep) = synth::run_nominal(&cfg).unwrap();
    assert_eq!(Verdict::of_status(s.status), Verdict::Ok);
    let resp = s.response.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("k.json");
    synth::save_controller(
        &path,
        &cfg.system,
        &resp,
        serde_json::to_value(&rep).unwrap(),
    )
    .unwrap();
    let back = synth::load_controller(&path).unwrap();
    assert_eq!(back.response.horizon, 10);
    // JSON keeps every tap to the last bits (shortest round-trip decimal; 1e-15 relative
    // allows for the parser's last-bit rounding).
    for (a, b) in [
        (&back.response.phi_ue, &resp.phi_ue),
        (&back.response.phi_xe, &resp.phi_xe),
    ] {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).amax() <= 1e-15 * (1.0 + y.amax()));
        }
    }
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"format\": \"something else\"}").unwrap();
    let e = synth::load_controller(&bad).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    assert!(e.to_string().contains("bad.json"), "{e}");
}
