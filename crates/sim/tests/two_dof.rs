//! The two-degree-of-freedom plan of the loop and the settings it needs.

use sightline_sim::pipeline::{Position, Reference};
use sightline_sim::two_dof::{check_rollouts, two_dof_task, CertificateForm};
use sightline_sim::SyntheticConfig;

struct Circle(usize);
impl Reference for Circle {
    fn at(&self, k: usize) -> Position {
        let a = std::f64::consts::TAU * (k % self.0) as f64 / self.0 as f64;
        [a.cos(), a.sin()]
    }
    fn period(&self) -> usize {
        self.0
    }
}

#[test]
fn the_plan_is_followed_exactly_and_passes_through_the_reference() {
    let (dt, gain) = (0.1, 0.1);
    let reference = Circle(50);
    let training: Vec<Vec<f64>> = (0..50).map(|k| reference.at(k).to_vec()).collect();
    let task = two_dof_task(&reference, dt, gain, 1.0, 20, 0.01, &training).unwrap();
    assert_eq!(task.assignment.len(), 20 + 50);
    // Simulate the double integrator under u_ff alone for two laps from x_plan(0).
    let mut x = task.states[0];
    for k in 0..100 {
        let c = reference.at(k);
        assert!(
            (x[0] - c[0]).abs() < 1e-9 && (x[2] - c[1]).abs() < 1e-9,
            "step {k}"
        );
        let u = task.u_ff[k % 50];
        x = [
            x[0] + dt * x[1],
            x[1] + gain * u[0],
            x[2] + dt * x[3],
            x[3] + gain * u[1],
        ];
    }
    // The plan passes through the training points: distance 0.
    assert!(sightline_sim::two_dof::plan_distance(&task).unwrap() < 1e-12);
    assert_eq!(task.start.half_width, vec![0.01, 0.0, 0.01, 0.0]);
}

#[test]
fn a_plan_the_plant_cannot_follow_is_refused() {
    // Input gain 1 on a plant with dt = 0.1 is followable (the plan adapts); a NaN reference
    // is not: the plan check names the field.
    struct Bad;
    impl Reference for Bad {
        fn at(&self, k: usize) -> Position {
            if k == 3 {
                [f64::NAN, 0.0]
            } else {
                [0.0, 0.0]
            }
        }
        fn period(&self) -> usize {
            10
        }
    }
    let err = two_dof_task(&Bad, 0.1, 0.1, 1.0, 5, 0.0, &[vec![0.0, 0.0]]).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("NaN") || msg.contains("finite"), "{msg}");
}

#[test]
fn two_dof_refuses_reference_offsets_and_noise_naming_the_field() {
    let mut cfg = SyntheticConfig::default();
    cfg.synthesis.certificate = CertificateForm::TwoDof;
    // The synthetic default has a reference offset.
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("rollouts.reference_offset"), "{e}");
    cfg.rollouts.reference_offset = 0.0;
    cfg.rollouts.reference_noise = 0.01;
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("rollouts.reference_noise"), "{e}");
    cfg.rollouts.reference_noise = 0.0;
    cfg.validate().unwrap();
    assert!(check_rollouts(
        CertificateForm::Waypoint,
        &SyntheticConfig::default().rollouts
    )
    .is_ok());
}

#[test]
fn max_radius_bounds_the_radius() {
    let mut cfg = SyntheticConfig::default();
    cfg.error_model.max_radius = Some(0.05);
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("error_model.radius_candidates"), "{e}");
    cfg.error_model.max_radius = Some(0.3);
    cfg.validate().unwrap();
    cfg.error_model.radius = Some(0.5);
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("error_model.radius"), "{e}");
    // The default is unchanged: no limit.
    assert_eq!(SyntheticConfig::default().error_model.max_radius, None);
}
