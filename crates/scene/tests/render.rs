//! Rendering: determinism across thread counts, depth against closed-form geometry and against
//! reprojection between two views, and the camera conventions.

use sightline_scene::{render, render_into, CameraSpec, Frame, Pose, Scene, SceneSettings};

fn scene() -> Scene {
    Scene::generate(7, &SceneSettings::default()).unwrap()
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn frames_are_byte_identical_for_every_thread_count_and_run() {
    let s = scene();
    for cam in [
        CameraSpec::carla_dashboard(200, 150),
        CameraSpec::carla_dashboard(64, 48).with_supersample(3),
    ] {
        let pose = s.reference_loop().pose_at_arclength(17.0);
        let one = in_pool(1, || render(&s, &cam, &pose).unwrap());
        let two = in_pool(2, || render(&s, &cam, &pose).unwrap());
        let five = in_pool(5, || render(&s, &cam, &pose).unwrap());
        assert_eq!(one, two);
        assert_eq!(one, five);
        // Reusing a frame that held another view gives the same bytes.
        let mut reused = in_pool(3, || render(&s, &cam, &Pose::new(1.0, 2.0, 0.5)).unwrap());
        render_into(&s, &cam, &pose, &mut reused).unwrap();
        assert_eq!(one, reused);
        // Not a constant image: the frame has structure.
        let distinct: std::collections::BTreeSet<u8> = one.rgb.iter().copied().collect();
        assert!(distinct.len() > 50, "{} distinct values", distinct.len());
        // A different scene seed gives a different town.
        let other = Scene::generate(8, &SceneSettings::default()).unwrap();
        assert_ne!(one, render(&other, &cam, &pose).unwrap());
    }
}

#[test]
fn road_depth_matches_the_ground_plane_in_closed_form() {
    // Looking along +x from the origin the lane ahead is open road: the ray through
    // pixel (u, v) below the horizon meets z = 0 at optical depth h fy / (v - cy).
    let s = scene();
    let cam = CameraSpec::carla_dashboard(800, 600);
    let f = render(&s, &cam, &Pose::new(0.0, 0.0, 0.0)).unwrap();
    for v in [420u32, 480, 540, 599] {
        for u in [380u32, 400, 420] {
            let expect = cam.mount.up * cam.fy / (f64::from(v) - cam.cy);
            let got = f64::from(f.depth[(v * 800 + u) as usize]);
            assert!(
                (got - expect).abs() < 1e-4 * expect,
                "({u},{v}): {got} vs {expect}"
            );
        }
    }
    // The top rows at the centre see the sky or a facade, never the ground (depth positive).
    assert!(f.depth.iter().all(|d| *d > 0.0));
    assert!(
        f.depth.iter().any(|d| d.is_infinite()),
        "some sky is visible"
    );
}

/// Fraction of pixels of `a` (with depth scaled by `depth_scale`) whose reprojection into `b`'s
/// camera lands inside `b` on the same surface, and the fraction of those whose colour agrees.
fn reprojection(a: &Frame, b: &Frame, cam: &CameraSpec, depth_scale: f32) -> (f64, f64, usize) {
    let (w, h) = (cam.width as i64, cam.height as i64);
    let (mut inside, mut same_surface, mut colour_ok) = (0usize, 0usize, 0usize);
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let d = a.depth[i] * depth_scale;
            if !d.is_finite() {
                continue;
            }
            let p = cam.back_project(&a.pose, u as f64, v as f64, f64::from(d));
            let Some((ub, vb, zb)) = cam.project(&b.pose, p) else {
                continue;
            };
            let (qu, qv) = (ub.round() as i64, vb.round() as i64);
            if qu < 1 || qv < 1 || qu >= w - 1 || qv >= h - 1 {
                continue;
            }
            inside += 1;
            // The exact projection lies within half a pixel of q: B's depth there is bracketed
            // by its 3x3 neighbourhood. Outside that bracket the point is hidden in B (or the
            // depth is wrong).
            let mut zlo = f32::INFINITY;
            let mut zhi = f32::NEG_INFINITY;
            let mut clo = [255u8; 3];
            let mut chi = [0u8; 3];
            for dv in -1..=1 {
                for du in -1..=1 {
                    let n = ((qv + dv) * w + qu + du) as usize;
                    zlo = zlo.min(b.depth[n]);
                    zhi = zhi.max(b.depth[n]);
                    for c in 0..3 {
                        clo[c] = clo[c].min(b.rgb[3 * n + c]);
                        chi[c] = chi[c].max(b.rgb[3 * n + c]);
                    }
                }
            }
            let zb = zb as f32;
            let tol = 1e-3 * zb;
            if zb < zlo - tol || zb > zhi + tol {
                continue;
            }
            same_surface += 1;
            // Colour: the same bracket argument (B's image between q and its neighbours stays
            // within their range) plus 6 levels for view-dependent effects that are not
            // geometry: haze depends on distance, and texture filtering on the footprint.
            let ok = (0..3).all(|c| {
                let x = a.rgb[3 * i + c];
                x + 6 >= clo[c] && x <= chi[c].saturating_add(6)
            });
            if ok {
                colour_ok += 1;
            }
        }
    }
    (
        same_surface as f64 / inside.max(1) as f64,
        colour_ok as f64 / same_surface.max(1) as f64,
        inside,
    )
}

#[test]
fn depth_reprojects_one_view_into_another() {
    let s = scene();
    let cam = CameraSpec::carla_dashboard(320, 240);
    let lp = s.reference_loop();
    let a = render(&s, &cam, &lp.pose_at_arclength(10.0)).unwrap();
    // Two metres further along the loop, shifted 0.5 m sideways and turned by 3 degrees.
    let mut pb = lp.pose_at_arclength(12.0);
    pb.x += 0.5 * pb.yaw.sin();
    pb.y -= 0.5 * pb.yaw.cos();
    pb.yaw += 3f64.to_radians();
    let b = render(&s, &cam, &pb).unwrap();
    let (surface, colour, inside) = reprojection(&a, &b, &cam, 1.0);
    eprintln!("inside {inside} surface {surface:.4} colour {colour:.4}");
    assert!(
        inside > 25_000,
        "only {inside} pixels reproject inside the second view"
    );
    assert!(
        surface > 0.9,
        "only {surface:.3} land on the surface the second view sees"
    );
    assert!(
        colour > 0.97,
        "only {colour:.3} of those have the second view's colour"
    );
    // The check can fail: depths 3% too long put the points elsewhere.
    let (surface_bad, _, _) = reprojection(&a, &b, &cam, 1.03);
    eprintln!("scaled: surface {surface_bad:.4}");
    assert!(
        surface_bad < surface - 0.2,
        "scaled depths still agree ({surface_bad:.3} vs {surface:.3})"
    );
}

#[test]
fn carla_intrinsics_and_projection_conventions() {
    let c = CameraSpec::carla_dashboard(800, 600);
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (400.0, 400.0, 400.0, 300.0));
    assert!((c.horizontal_fov_degrees() - 90.0).abs() < 1e-12);
    let small = CameraSpec::carla_dashboard(400, 300);
    assert_eq!((small.fx, small.cx, small.cy), (200.0, 200.0, 150.0));
    assert!((small.horizontal_fov_degrees() - 90.0).abs() < 1e-12);
    // Heading +y (yaw 90 degrees): a point 10 m ahead and 2 m to the right (east) projects right
    // of the centre, a point above the camera projects above the centre.
    let pose = Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
    let ahead = [1.0 + 2.0, 2.0 + 1.6 + 10.0, 1.7];
    let (u, v, z) = c.project(&pose, ahead).unwrap();
    assert!((u - (400.0 + 400.0 * 2.0 / 10.0)).abs() < 1e-9 && (v - 300.0).abs() < 1e-9);
    assert!((z - 10.0).abs() < 1e-9);
    let up = [1.0, 2.0 + 1.6 + 10.0, 1.7 + 1.0];
    assert!(c.project(&pose, up).unwrap().1 < 300.0);
    let back = c.back_project(&pose, u, v, z);
    for k in 0..3 {
        assert!((back[k] - ahead[k]).abs() < 1e-9);
    }
}

#[test]
fn invalid_cameras_and_poses_are_typed_errors() {
    let s = scene();
    let bad = |cam: CameraSpec, pose: Pose, field: &str| {
        let e = render(&s, &cam, &pose).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    };
    let ok = CameraSpec::carla_dashboard(64, 48);
    bad(
        CameraSpec::carla_dashboard(0, 48),
        Pose::default(),
        "camera.width",
    );
    bad(
        CameraSpec::carla_dashboard(64, 100_000),
        Pose::default(),
        "camera.height",
    );
    bad(
        ok.with_supersample(0),
        Pose::default(),
        "camera.supersample",
    );
    bad(ok, Pose::new(f64::NAN, 0.0, 0.0), "pose.x");
    bad(ok, Pose::new(0.0, 0.0, f64::INFINITY), "pose.yaw");
    // A camera inside a building renders (it sees through the walls it is inside of).
    let mut inside = None;
    'search: for x in -60..60 {
        for y in -20..100 {
            if s.is_inside_object(f64::from(x) + 1.6, f64::from(y), -0.5) {
                inside = Some(Pose::new(f64::from(x), f64::from(y), 0.0));
                break 'search;
            }
        }
    }
    let pose = inside.expect("some building");
    assert!(render(&s, &ok, &pose).is_ok());
}
