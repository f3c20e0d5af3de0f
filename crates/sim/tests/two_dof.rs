//! The two-degree-of-freedom plan of the loop and the settings it needs.

use sightline_sim::pipeline::{Position, Reference};
use sightline_sim::two_dof::{
    check_plan, check_rollouts, two_dof_task, CertificateForm, PlanSource,
};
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
    let task = two_dof_task(
        &reference,
        PlanSource::Reference,
        dt,
        gain,
        1.0,
        20,
        0.01,
        &training,
    )
    .unwrap();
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
    let err = two_dof_task(
        &Bad,
        PlanSource::Reference,
        0.1,
        0.1,
        1.0,
        5,
        0.0,
        &[vec![0.0, 0.0]],
    )
    .unwrap_err();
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

#[test]
fn a_plan_through_the_training_points_is_followed_exactly() {
    // Training points: the circle of radius 1.01 at the half steps of a 40-step reference, so no
    // training point lies on the reference (distance >= 0.01 from every reference point).
    let (dt, gain) = (0.1, 0.1);
    let reference = Circle(40);
    let training: Vec<Vec<f64>> = (0..80)
        .map(|j| {
            let a = std::f64::consts::TAU * j as f64 / 80.0;
            vec![1.01 * a.cos(), 1.01 * a.sin()]
        })
        .collect();
    let through = two_dof_task(
        &reference,
        PlanSource::Training,
        dt,
        gain,
        1.0,
        10,
        0.0,
        &training,
    )
    .unwrap();
    let along = two_dof_task(
        &reference,
        PlanSource::Reference,
        dt,
        gain,
        1.0,
        10,
        0.0,
        &training,
    )
    .unwrap();
    // Reference point k sits at angle 2 pi k / 40 = training point 2k's angle: nearest is
    // training point 2k, 0.01 away radially.
    let mut x = through.states[0];
    for k in 0..80 {
        let q = &training[(2 * k) % 80];
        assert!(
            (x[0] - q[0]).abs() < 1e-9 && (x[2] - q[1]).abs() < 1e-9,
            "step {k}: {x:?} vs {q:?}"
        );
        let r = reference.at(k);
        let o = through.plan_offset[k % 40];
        assert!((o[0] - (q[0] - r[0])).abs() < 1e-12 && (o[1] - (q[1] - r[1])).abs() < 1e-12);
        let u = through.u_ff[k % 40];
        x = [
            x[0] + dt * x[1],
            x[1] + gain * u[0],
            x[2] + dt * x[3],
            x[3] + gain * u[1],
        ];
    }
    assert!(sightline_sim::two_dof::plan_distance(&through).unwrap() < 1e-12);
    // Along the reference the distance is the radial 0.01 (inf-norm: 0.01 max(|cos|, |sin|)).
    let d = sightline_sim::two_dof::plan_distance(&along).unwrap();
    assert!((d - 0.01).abs() < 1e-9, "{d}");
    assert!(along.plan_offset.iter().all(|o| *o == [0.0, 0.0]));
}

#[test]
fn a_plan_through_training_points_needs_the_two_dof_form() {
    let e = check_plan(CertificateForm::Known, PlanSource::Training)
        .unwrap_err()
        .to_string();
    assert!(e.contains("synthesis.plan"), "{e}");
    assert!(check_plan(CertificateForm::TwoDof, PlanSource::Training).is_ok());
    assert!(check_plan(CertificateForm::Waypoint, PlanSource::Reference).is_ok());
}
