//! Visual odometry for the perception map of Figure 3(b) of Dean, Matni, Recht, Ye, *Robust
//! Guarantees for Perception-Based Control*: localise a camera image against a database of
//! posed reference images.
//!
//! Modules, one per stage:
//!
//! - [`image`]: an 8-bit grayscale image, bilinear resampling, the 7x7 Gaussian.
//! - [`orb`]: ORB as ORB-SLAM extracts it (8-level pyramid with scale 1.2, FAST-9 with a
//!   per-cell fallback threshold 15 then 5, keypoints spread over every level, intensity-centroid
//!   orientation, steered BRIEF with a fixed seeded 256-pair pattern).
//! - [`descriptor`]: Hamming distance, two-nearest search (`popcnt`, or AVX2 8 at a time),
//!   ratio-test matching.
//! - [`pnp`]: P3P in a seeded RANSAC, Levenberg-Marquardt on the inliers' reprojection error.
//! - [`database`]: the posed image database (features and 3D landmarks from depth), candidate
//!   frames from a global descriptor of the query image, vocabulary-restricted matching, pose.
//!
//! Every failure is a typed [`VoError`] (too few matches, too few inliers, degenerate geometry,
//! bad input); nothing panics on an image it cannot localise.
//!
//! # Why our own ORB
//!
//! `kornia-imgproc` 0.2.0 has an ORB-SLAM-style extractor, measured here (a scratch program on
//! an 800 x 600 procedural texture, `n_keypoints = 3500`, thresholds 15/255 then 5/255, one
//! rayon thread, the 2-core machine under a load of about 4): its `u8` pipeline took **192 ms**
//! per image and returned 6,511 keypoints (the cap was not applied), its `f32` pipeline
//! 2.3 s; its fallback threshold is applied to the whole level when it has fewer than 10
//! corners, not per cell as ORB-SLAM does; it also pins `faer = 0.24.4` and needs Rust 1.89.
//! `imageproc` 0.27 has FAST and an unsteered BRIEF but no pyramid, no steering and no
//! distribution. ORB itself is a few hundred lines; written here (integer code on row slices
//! that the compiler vectorises: a FAST pre-test on 4 consecutive even circle pixels, the score
//! on survivors only, orientation moments on masked 32-pixel rows, a blur with mirrored taps
//! streamed over 7 rows, BRIEF on a copied patch; a fixed pattern), it takes about 81 million
//! instructions, about 8 ms of CPU, for 3,500 features at 800 x 600 on one core (`sightline
//! bench --vo` reports wall and CPU time; `BENCHMARKS.md`). The PnP solver
//! is written here too: the only maintained alternative is kornia's (f32, the same pin), and
//! P3P + RANSAC + Levenberg-Marquardt is small and testable against closed-form poses.
#![warn(missing_docs)]

pub mod database;
pub mod descriptor;
pub mod error;
pub mod image;
pub mod orb;
pub mod pnp;

pub use database::{Database, DatabaseFrame, Localisation, PosedFrame, VoSettings};
pub use descriptor::{match_brute_force, Descriptor, Match, MatchSettings};
pub use error::VoError;
pub use image::GrayImage;
pub use orb::{Features, Keypoint, OrbExtractor, OrbSettings};
pub use pnp::{solve_pnp_ransac, Correspondence, Intrinsics, PnpResult, PnpSettings, Pose};
