//! ORB on a synthetic textured image: keypoints repeat, and descriptors match, under a known
//! rotation and scale change.

use sightline_vo::{match_brute_force, GrayImage, MatchSettings, OrbExtractor, OrbSettings};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mid-grey background with 400 random filled rectangles and discs of random grey levels
/// (many corners at all scales), lightly blurred.
fn texture(w: usize, h: usize, seed: u64) -> GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut img = vec![128u8; w * h];
    for _ in 0..400 {
        let v: u8 = rng.random_range(0..=255);
        let cx = rng.random_range(0.0..w as f64);
        let cy = rng.random_range(0.0..h as f64);
        let s = rng.random_range(4.0..40.0);
        let disc = rng.random::<bool>();
        let (x0, x1) = ((cx - s).max(0.0) as usize, ((cx + s) as usize).min(w));
        let (y0, y1) = ((cy - s).max(0.0) as usize, ((cy + s) as usize).min(h));
        for y in y0..y1 {
            for x in x0..x1 {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                if !disc || dx * dx + dy * dy < s * s {
                    img[y * w + x] = v;
                }
            }
        }
    }
    GrayImage::new(w, h, img).unwrap().gaussian_blur_7()
}

/// `out(x') = in(A^-1 (x' - c') + c)`: rotation by `angle` and scaling by `scale` about the
/// centres, bilinear, background 128.
fn warp(src: &GrayImage, angle: f64, scale: f64) -> GrayImage {
    let (w, h) = (src.width(), src.height());
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let (s, c) = angle.sin_cos();
    let mut out = vec![128u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = ((x as f64 - cx) / scale, (y as f64 - cy) / scale);
            let sx = c * dx + s * dy + cx;
            let sy = -s * dx + c * dy + cy;
            if sx < 0.0 || sy < 0.0 || sx >= (w - 1) as f64 || sy >= (h - 1) as f64 {
                continue;
            }
            let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
            let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
            let p = |xx: usize, yy: usize| src.get(xx, yy) as f64;
            let v = p(x0, y0) * (1.0 - fx) * (1.0 - fy)
                + p(x0 + 1, y0) * fx * (1.0 - fy)
                + p(x0, y0 + 1) * (1.0 - fx) * fy
                + p(x0 + 1, y0 + 1) * fx * fy;
            out[y * w + x] = v.round() as u8;
        }
    }
    GrayImage::new(w, h, out).unwrap()
}

/// Forward map of `warp`: where source pixel `(x, y)` lands.
fn forward(w: usize, h: usize, angle: f64, scale: f64, x: f64, y: f64) -> (f64, f64) {
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let (s, c) = angle.sin_cos();
    let (dx, dy) = (x - cx, y - cy);
    (
        scale * (c * dx - s * dy) + cx,
        scale * (s * dx + c * dy) + cy,
    )
}

struct Outcome {
    repeatability: f64,
    matches: usize,
    precision: f64,
}

fn check(angle: f64, scale: f64) -> Outcome {
    let (w, h) = (640, 480);
    let a = texture(w, h, 11);
    let b = warp(&a, angle, scale);
    let ex = OrbExtractor::new(OrbSettings {
        n_features: 1500,
        ..OrbSettings::default()
    })
    .unwrap();
    let fa = ex.extract(&a).unwrap();
    let fb = ex.extract(&b).unwrap();
    assert!(
        fa.len() > 1000 && fb.len() > 1000,
        "{} {}",
        fa.len(),
        fb.len()
    );
    // Repeatability: keypoints of A that land well inside B and have a keypoint of B within
    // 2 px times the coarser scale.
    let mut inside = 0;
    let mut repeated = 0;
    for k in &fa.keypoints {
        let (x, y) = forward(w, h, angle, scale, k.x as f64, k.y as f64);
        if x < 40.0 || y < 40.0 || x > w as f64 - 40.0 || y > h as f64 - 40.0 {
            continue;
        }
        inside += 1;
        let tol = 2.0 * 1.2f64.powi(k.octave as i32) * scale.max(1.0);
        if fb.keypoints.iter().any(|q| {
            let (ddx, ddy) = (q.x as f64 - x, q.y as f64 - y);
            ddx * ddx + ddy * ddy < tol * tol
        }) {
            repeated += 1;
        }
    }
    let m = match_brute_force(&fa.descriptors, &fb.descriptors, &MatchSettings::default());
    let correct = m
        .iter()
        .filter(|mm| {
            let k = fa.keypoints[mm.query];
            let (x, y) = forward(w, h, angle, scale, k.x as f64, k.y as f64);
            let q = fb.keypoints[mm.train];
            let tol = 3.0 * 1.2f64.powi(k.octave.max(q.octave) as i32);
            (q.x as f64 - x).hypot(q.y as f64 - y) < tol
        })
        .count();
    Outcome {
        repeatability: repeated as f64 / inside as f64,
        matches: m.len(),
        precision: correct as f64 / m.len().max(1) as f64,
    }
}

#[test]
fn identical_images_match_one_to_one() {
    let a = texture(400, 300, 3);
    let ex = OrbExtractor::new(OrbSettings {
        n_features: 800,
        ..OrbSettings::default()
    })
    .unwrap();
    let fa = ex.extract(&a).unwrap();
    let fb = ex.extract(&a).unwrap();
    assert_eq!(fa, fb, "extraction is deterministic");
    let m = match_brute_force(&fa.descriptors, &fb.descriptors, &MatchSettings::default());
    // Exact duplicates (distance 0) are ambiguous only when two keypoints share a descriptor.
    assert!(
        m.len() as f64 > 0.9 * fa.len() as f64,
        "{} of {}",
        m.len(),
        fa.len()
    );
    assert!(m.iter().all(|mm| mm.distance == 0));
}

#[test]
fn rotation_by_30_degrees() {
    let o = check(30f64.to_radians(), 1.0);
    eprintln!(
        "rotation 30 deg: repeatability {:.2}, {} matches, precision {:.2}",
        o.repeatability, o.matches, o.precision
    );
    assert!(o.repeatability > 0.5, "repeatability {}", o.repeatability);
    assert!(o.matches > 150, "{} matches", o.matches);
    assert!(o.precision > 0.9, "precision {}", o.precision);
}

#[test]
fn scale_change_of_1_44() {
    // Two pyramid levels apart: the pyramid must carry the matches.
    let o = check(0.0, 1.0 / 1.44);
    eprintln!(
        "scale 1/1.44: repeatability {:.2}, {} matches, precision {:.2}",
        o.repeatability, o.matches, o.precision
    );
    assert!(o.repeatability > 0.4, "repeatability {}", o.repeatability);
    assert!(o.matches > 100, "{} matches", o.matches);
    assert!(o.precision > 0.9, "precision {}", o.precision);
}

#[test]
fn keypoints_are_spread_over_the_image() {
    // Texture only in the left third: the distribution still fills it, and the fallback
    // threshold finds keypoints in the weakly textured rest (a low-contrast pattern).
    let (w, h) = (480, 360);
    let strong = texture(w, h, 5);
    let data: Vec<u8> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if x < w / 3 {
                strong.as_slice()[i]
            } else {
                // Checkerboard of contrast 10 (below threshold 15, above 5).
                120 + 10 * (((x / 12) + (y / 12)) % 2) as u8
            }
        })
        .collect();
    let img = GrayImage::new(w, h, data).unwrap();
    let ex = OrbExtractor::new(OrbSettings {
        n_features: 1000,
        ..OrbSettings::default()
    })
    .unwrap();
    let f = ex.extract(&img).unwrap();
    let right = f
        .keypoints
        .iter()
        .filter(|k| k.x > (w / 3 + 20) as f32)
        .count();
    assert!(
        right > 100,
        "only {right} keypoints in the low-contrast two thirds"
    );
    // Without the fallback (min threshold = threshold) the low-contrast part yields nothing.
    let ex15 = OrbExtractor::new(OrbSettings {
        n_features: 1000,
        fast_min_threshold: 15,
        ..OrbSettings::default()
    })
    .unwrap();
    let f15 = ex15.extract(&img).unwrap();
    let right15 = f15
        .keypoints
        .iter()
        .filter(|k| k.x > (w / 3 + 20) as f32)
        .count();
    assert!(right15 < right / 10, "{right15} vs {right}");
}

/// The run-time dispatched extractor (AVX2 where the CPU has it) gives exactly the features of
/// the portable code path. On a CPU without AVX2 both calls run the portable code, so the
/// comparison could not fail there: the test says so and fails, unless
/// `SIGHTLINE_ALLOW_NO_AVX2=1` declares that such a machine is expected (then only the portable
/// path's feature count is checked).
#[test]
fn dispatched_and_portable_extraction_agree_exactly() {
    let img = texture(320, 240, 5);
    let ex = OrbExtractor::new(OrbSettings::default()).unwrap();
    let b = ex.extract_impl(&img).unwrap();
    assert!(b.len() > 300, "{}", b.len());
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = false;
    if !avx2 {
        assert!(
            std::env::var_os("SIGHTLINE_ALLOW_NO_AVX2").is_some(),
            "this CPU has no AVX2: the dispatched extractor is the portable one, so comparing \
             them tests nothing here (set SIGHTLINE_ALLOW_NO_AVX2=1 to accept that)"
        );
        eprintln!("no AVX2: dispatched == portable by construction; only the count was checked");
        return;
    }
    let a = ex.extract(&img).unwrap();
    assert_eq!(a, b);
}
