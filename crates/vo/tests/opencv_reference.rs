//! Cross-check against OpenCV (ORB + BFMatcher + solvePnPRansac + solvePnPRefineLM), run by
//! `tools/reference/vo_reference.py` on exactly these rendered frames (written by the
//! `vo_export` example); its results are the committed fixture `fixtures/opencv_vo.json`.
//!
//! For every query frame, both implementations localise against the same database frame. The
//! test checks that (1) both poses are near the truth, (2) they agree with each other, and
//! (3) the inlier counts are of the same order. OpenCV's ORB differs from ours in its pattern,
//! its distribution and its edge threshold, so the counts are compared by ratio, not equality.

mod common;

use sightline_vo::{Database, OrbExtractor, PosedFrame, VoSettings};

#[test]
fn poses_and_inliers_agree_with_opencv() {
    let fixture: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/opencv_vo.json")).expect("fixture");
    let set = common::ReferenceSet::render();
    assert_eq!(fixture["export"]["width"], set.width);
    assert_eq!(fixture["export"]["scene_seed"], common::SCENE_SEED);
    let posed: Vec<PosedFrame<'_>> = set
        .database
        .iter()
        .map(|f| PosedFrame {
            image: &f.gray,
            depth: &f.depth,
            pose: f.pose,
        })
        .collect();
    let db = Database::build(&posed, set.intrinsics, VoSettings::default()).expect("database");
    let ex = OrbExtractor::new(VoSettings::default().orb).expect("orb");
    let queries = fixture["queries"].as_array().expect("queries");
    assert_eq!(queries.len(), set.queries.len());
    let mut compared = 0;
    for (i, ((q, frame), cv)) in set.queries.iter().zip(queries).enumerate() {
        assert_eq!(cv["name"], format!("query_{i:02}"));
        let truth = q.pose.camera_center();
        let ours = db
            .localise_in_frame(&ex.extract(&q.gray).expect("orb"), *frame, i as u64)
            .unwrap_or_else(|e| panic!("query {i}: {e}"));
        let c = ours.pose.camera_center();
        let our_err = (c - truth).amax();
        if cv["ok"] != true {
            // OpenCV failed: ours must still be near the truth.
            assert!(our_err < 0.1, "query {i}: error {our_err} m");
            continue;
        }
        let r: Vec<f64> = cv["translation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let rot: Vec<Vec<f64>> = cv["rotation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                row.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect();
        let rm = nalgebra::Matrix3::from_fn(|a, b| rot[a][b]);
        let cv_centre = -(rm.transpose() * nalgebra::Vector3::new(r[0], r[1], r[2]));
        let cv_err = (cv_centre - truth).amax();
        assert!(
            (cv_err - cv["centre_error_m"].as_f64().unwrap()).abs() < 1e-6,
            "query {i}: the fixture's truth differs from the rendered frame's"
        );
        let between = (c - cv_centre).amax();
        eprintln!(
            "query {i}: ours {our_err:.4} m ({} inliers), OpenCV {cv_err:.4} m ({} inliers), apart {between:.4} m",
            ours.inliers, cv["inliers"]
        );
        assert!(our_err < 0.1, "query {i}: our error {our_err} m");
        assert!(
            our_err <= 2.0 * cv_err + 0.02,
            "query {i}: ours {our_err} vs OpenCV {cv_err}"
        );
        assert!(
            between < 0.12,
            "query {i}: the two poses are {between} m apart"
        );
        let ratio = ours.inliers as f64 / cv["inliers"].as_f64().unwrap();
        assert!(
            (0.25..=4.0).contains(&ratio),
            "query {i}: inlier ratio {ratio}"
        );
        compared += 1;
    }
    assert!(compared >= 10, "only {compared} queries compared");
}
