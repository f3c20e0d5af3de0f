//! Perception datasets `{(x_i, z_i, C x_i)}` and their `.npz` files.
//!
//! A [`PerceptionDataset`] holds `N` samples of state `x_i ∈ R^n`, image `z_i = q(x_i)`
//! (`height x width`, `f32`, row-major as rendered by [`crate::camera`]) and label
//! `y_i = C x_i ∈ R^p` (the positions the perception map must predict).
//!
//! # File format
//! [`PerceptionDataset::save_npz`] writes an uncompressed `.npz` archive (as `numpy.savez`) with
//! three C-ordered arrays; `numpy.load(path)` gives
//!
//! | name     | dtype     | shape       |
//! |----------|-----------|-------------|
//! | `states` | `float64` | `(N, n)`    |
//! | `images` | `float32` | `(N, H, W)` |
//! | `labels` | `float64` | `(N, p)`    |
//!
//! [`PerceptionDataset::load_npz`] reads such archives, including Fortran-ordered arrays written
//! by numpy; compressed archives (`numpy.savez_compressed`) are not supported.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use nalgebra::DMatrix;
use ndarray::{Array2, Array3};
use ndarray_npy::{NpzReader, NpzWriter};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::error::{check_len, checked_product, VisionError};
use crate::io::write_atomically;
use crate::ridge::RegressionData;

/// `N` samples of states, images and labels, stored row-major (see the module docs).
///
/// Serialises as its fields; deserialising checks the shapes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DatasetData")]
pub struct PerceptionDataset {
    state_dim: usize,
    height: usize,
    width: usize,
    label_dim: usize,
    states: Vec<f64>,
    images: Vec<f32>,
    labels: Vec<f64>,
}

/// Unvalidated mirror of [`PerceptionDataset`] for deserialisation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DatasetData {
    state_dim: usize,
    height: usize,
    width: usize,
    label_dim: usize,
    states: Vec<f64>,
    images: Vec<f32>,
    labels: Vec<f64>,
}

impl TryFrom<DatasetData> for PerceptionDataset {
    type Error = VisionError;
    fn try_from(d: DatasetData) -> Result<Self, VisionError> {
        PerceptionDataset::new(
            d.state_dim,
            d.height,
            d.width,
            d.label_dim,
            d.states,
            d.images,
            d.labels,
        )
    }
}

impl PerceptionDataset {
    /// A dataset from row-major parts: `states` is `N x state_dim`, `images` is
    /// `N x (height * width)`, `labels` is `N x label_dim`, with the same `N` (possibly 0).
    pub fn new(
        state_dim: usize,
        height: usize,
        width: usize,
        label_dim: usize,
        states: Vec<f64>,
        images: Vec<f32>,
        labels: Vec<f64>,
    ) -> Result<Self, VisionError> {
        for (what, v) in [
            ("dataset state_dim", state_dim),
            ("dataset image height", height),
            ("dataset image width", width),
            ("dataset label_dim", label_dim),
        ] {
            if v == 0 {
                return Err(VisionError::ZeroSize { what, value: v });
            }
        }
        let n = states.len() / state_dim;
        let pix = checked_product("dataset image height * width", height, width)?;
        let n_states = checked_product("dataset N * state_dim", n, state_dim)?;
        let n_pixels = checked_product("dataset N * height * width", n, pix)?;
        let n_labels = checked_product("dataset N * label_dim", n, label_dim)?;
        check_len(
            "dataset states length (N * state_dim)",
            n_states,
            states.len(),
        )?;
        check_len(
            "dataset images length (N * height * width)",
            n_pixels,
            images.len(),
        )?;
        check_len(
            "dataset labels length (N * label_dim)",
            n_labels,
            labels.len(),
        )?;
        Ok(Self {
            state_dim,
            height,
            width,
            label_dim,
            states,
            images,
            labels,
        })
    }

    /// Renders `z_i = q(C x_i)` for every state and labels it with `y_i = C x_i`.
    ///
    /// `c` is the `p x n` sensing matrix (`p` must equal the camera's position dimension). Sample
    /// `i` draws its pixel noise (if the camera has any) from `ChaCha8Rng::seed_from_u64(noise_seed)`
    /// on stream `i`; rendering is parallel and bit-identical for any thread count.
    pub fn render<const D: usize>(
        camera: &dyn Camera,
        states: &[[f64; D]],
        c: &DMatrix<f64>,
        noise_seed: u64,
    ) -> Result<Self, VisionError> {
        if D == 0 {
            return Err(VisionError::ZeroSize {
                what: "state dimension",
                value: 0,
            });
        }
        check_len("sensing matrix C columns (state dim)", D, c.ncols())?;
        check_len(
            "sensing matrix C rows (camera position dim)",
            camera.position_dim(),
            c.nrows(),
        )?;
        let p = c.nrows();
        let (height, width) = camera.image_shape();
        let pix = camera.image_len();
        let n = states.len();
        let mut labels = vec![0.0; checked_product("dataset N * position dim", n, p)?];
        for (x, y) in states.iter().zip(labels.chunks_exact_mut(p)) {
            for (k, yk) in y.iter_mut().enumerate() {
                *yk = (0..D).map(|j| c[(k, j)] * x[j]).sum();
            }
        }
        let mut images = vec![0.0f32; checked_product("dataset N * image_len", n, pix)?];
        images
            .par_chunks_mut(pix)
            .zip(labels.par_chunks(p))
            .enumerate()
            .try_for_each(|(i, (img, y))| {
                let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
                rng.set_stream(i as u64);
                camera.render(y, Some(&mut rng), img)
            })?;
        let flat = states.iter().flatten().copied().collect();
        Self::new(D, height, width, p, flat, images, labels)
    }

    /// Number of samples `N`.
    pub fn len(&self) -> usize {
        self.states.len() / self.state_dim
    }

    /// Whether `N = 0`.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// State dimension `n`.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Image shape `(height, width)`.
    pub fn image_shape(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// Pixels per image `height * width`.
    pub fn image_len(&self) -> usize {
        self.height * self.width
    }

    /// Label dimension `p`.
    pub fn label_dim(&self) -> usize {
        self.label_dim
    }

    /// Row-major `N x n` states.
    pub fn states(&self) -> &[f64] {
        &self.states
    }

    /// Row-major `N x (height * width)` images.
    pub fn images(&self) -> &[f32] {
        &self.images
    }

    /// Row-major `N x p` labels.
    pub fn labels(&self) -> &[f64] {
        &self.labels
    }

    /// State `i` (`None` if out of range).
    pub fn state(&self, i: usize) -> Option<&[f64]> {
        self.states.chunks_exact(self.state_dim).nth(i)
    }

    /// Image `i` (`None` if out of range).
    pub fn image(&self, i: usize) -> Option<&[f32]> {
        self.images.chunks_exact(self.image_len()).nth(i)
    }

    /// Label `i` (`None` if out of range).
    pub fn label(&self, i: usize) -> Option<&[f64]> {
        self.labels.chunks_exact(self.label_dim).nth(i)
    }

    /// Images and labels as ridge-regression data.
    pub fn regression_data(&self) -> RegressionData<'_> {
        RegressionData {
            images: &self.images,
            labels: &self.labels,
            image_len: self.image_len(),
            output_dim: self.label_dim,
        }
    }

    /// Writes the dataset as an uncompressed `.npz` (see the module docs) atomically: to a
    /// temporary file in the same directory, then renamed over `path`.
    pub fn save_npz(&self, path: &Path) -> Result<(), VisionError> {
        let npz_err = |e: &dyn std::fmt::Display| VisionError::Npz {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let n = self.len();
        let states = Array2::from_shape_vec((n, self.state_dim), self.states.clone())
            .map_err(|e| npz_err(&e))?;
        let images = Array3::from_shape_vec((n, self.height, self.width), self.images.clone())
            .map_err(|e| npz_err(&e))?;
        let labels = Array2::from_shape_vec((n, self.label_dim), self.labels.clone())
            .map_err(|e| npz_err(&e))?;
        write_atomically(path, |file| {
            let mut npz = NpzWriter::new(BufWriter::new(file));
            npz.add_array("states", &states).map_err(|e| npz_err(&e))?;
            npz.add_array("images", &images).map_err(|e| npz_err(&e))?;
            npz.add_array("labels", &labels).map_err(|e| npz_err(&e))?;
            let writer = npz.finish().map_err(|e| npz_err(&e))?;
            writer.into_inner().map_err(|e| npz_err(&e.error()))?;
            Ok(())
        })
    }

    /// Reads a `.npz` with arrays `states` `(N, n)` float64, `images` `(N, H, W)` float32 and
    /// `labels` `(N, p)` float64 (C or Fortran order), checking the shapes agree.
    pub fn load_npz(path: &Path) -> Result<Self, VisionError> {
        let npz_err = |e: &dyn std::fmt::Display| VisionError::Npz {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let file = File::open(path).map_err(|source| VisionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut npz = NpzReader::new(std::io::BufReader::new(file)).map_err(|e| npz_err(&e))?;
        let named = |name: &str, e: &dyn std::fmt::Display| VisionError::Npz {
            path: path.to_path_buf(),
            message: format!(
                "array `{name}`: {e} (expected an uncompressed .npz with states (N,n) float64, \
                 images (N,H,W) float32, labels (N,p) float64)"
            ),
        };
        let states: Array2<f64> = npz.by_name("states").map_err(|e| named("states", &e))?;
        let images: Array3<f32> = npz.by_name("images").map_err(|e| named("images", &e))?;
        let labels: Array2<f64> = npz.by_name("labels").map_err(|e| named("labels", &e))?;
        let n = states.nrows();
        check_len("npz images first dimension (N)", n, images.shape()[0])?;
        check_len("npz labels first dimension (N)", n, labels.nrows())?;
        // `iter()` walks in logical (row-major) order whatever the memory layout.
        Self::new(
            states.ncols(),
            images.shape()[1],
            images.shape()[2],
            labels.ncols(),
            states.iter().copied().collect(),
            images.iter().copied().collect(),
            labels.iter().copied().collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{BlurryCircleCamera, CameraConfig};
    use crate::trajectories::position_matrix;

    fn small_camera(noise: f64) -> BlurryCircleCamera {
        BlurryCircleCamera::new(CameraConfig {
            width: 6,
            height: 4,
            pixel_noise_std: noise,
            ..CameraConfig::default()
        })
        .unwrap()
    }

    fn states() -> Vec<[f64; 4]> {
        (0..5)
            .map(|i| [0.1 * i as f64, 1.0, -0.2 * i as f64, -1.0])
            .collect()
    }

    #[test]
    fn render_labels_and_images() {
        let cam = small_camera(0.0);
        let ds = PerceptionDataset::render(&cam, &states(), &position_matrix(), 0).unwrap();
        assert_eq!(ds.len(), 5);
        assert_eq!(ds.image_shape(), (4, 6));
        let mut z = vec![0.0f32; 24];
        for i in 0..5 {
            let x = ds.state(i).unwrap();
            // C selects entries 0 and 2: exact copies (structural).
            assert_eq!(ds.label(i).unwrap(), &[x[0], x[2]]);
            cam.render(&[x[0], x[2]], None, &mut z).unwrap();
            assert_eq!(ds.image(i).unwrap(), &z[..]);
        }
        assert!(ds.state(5).is_none());
        // Noise: per-sample streams, independent of the thread count.
        let noisy = small_camera(0.1);
        let a = PerceptionDataset::render(&noisy, &states(), &position_matrix(), 4).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool
            .install(|| PerceptionDataset::render(&noisy, &states(), &position_matrix(), 4))
            .unwrap();
        assert_eq!(a, b);
        assert_ne!(a.image(0), a.image(1));
    }

    #[test]
    fn npz_round_trip_and_atomic_write() {
        let ds = PerceptionDataset::render(&small_camera(0.05), &states(), &position_matrix(), 1)
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("data.npz");
        ds.save_npz(&path).unwrap();
        // Regression (issue 7, item 8): the dataset was written with mode 0600 (tempfile's
        // default); it must get the mode the umask gives a new file.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let reference = dir.path().join("reference");
            std::fs::File::create(&reference).unwrap();
            let mode =
                |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&path), mode(&reference));
            std::fs::remove_file(&reference).unwrap();
        }
        // Overwrite in place: still one file, no temporaries left.
        ds.save_npz(&path).unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // Binary round trip is exact (structural).
        assert_eq!(PerceptionDataset::load_npz(&path).unwrap(), ds);
        assert!(matches!(
            PerceptionDataset::load_npz(&dir.path().join("missing.npz")),
            Err(VisionError::Io { .. })
        ));
    }

    /// `tests/fixtures/tiny_dataset.npz` was written by numpy (`tests/fixtures/make_tiny_dataset.py`)
    /// with values given by formulas, checked here independently of our writer. `images` is
    /// stored in Fortran order there to exercise layout handling.
    #[test]
    fn reads_numpy_fixture() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny_dataset.npz");
        let ds = PerceptionDataset::load_npz(&path).unwrap();
        assert_eq!(
            (ds.len(), ds.state_dim(), ds.image_shape(), ds.label_dim()),
            (3, 4, (2, 5), 2)
        );
        for i in 0..3 {
            for j in 0..4 {
                // states[i, j] = i + j / 8: exactly representable.
                assert_eq!(ds.state(i).unwrap()[j], i as f64 + j as f64 / 8.0);
            }
            for r in 0..2 {
                for c in 0..5 {
                    // images[i, r, c] = (100 i + 10 r + c) / 256: exact in float32.
                    let want = (100 * i + 10 * r + c) as f32 / 256.0;
                    assert_eq!(ds.image(i).unwrap()[r * 5 + c], want);
                }
            }
            assert_eq!(ds.label(i).unwrap(), &[i as f64 + 0.0, i as f64 + 0.25]);
        }
    }

    /// Interoperability with numpy itself. The one optional test of the suite (named so): it
    /// needs python3 with numpy, which `.ci/run` installs (and sets `SIGHTLINE_REQUIRE_NUMPY=1`,
    /// so that there a missing numpy is a failure); elsewhere, without numpy, it prints that it
    /// did not run.
    #[test]
    fn optional_numpy_reads_what_we_write() {
        let probe = std::process::Command::new("python3")
            .args(["-c", "import numpy"])
            .output();
        if !matches!(probe, Ok(ref o) if o.status.success()) {
            // CI (.ci/run) installs numpy and sets SIGHTLINE_REQUIRE_NUMPY=1: there a missing
            // numpy is a failure, not a silent pass.
            assert!(
                std::env::var_os("SIGHTLINE_REQUIRE_NUMPY").is_none(),
                "SIGHTLINE_REQUIRE_NUMPY is set but python3 cannot import numpy"
            );
            eprintln!("WARNING: python3 with numpy not available; optional_numpy_reads_what_we_write did NOT run (set SIGHTLINE_REQUIRE_NUMPY=1 to make this a failure)");
            return;
        }
        let ds = PerceptionDataset::render(&small_camera(0.0), &states(), &position_matrix(), 0)
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("data.npz");
        ds.save_npz(&path).unwrap();
        // Python prints dtypes, shapes and a few values; values printed with repr round-trip.
        let script = r#"
import sys, numpy as np
d = np.load(sys.argv[1])
print(sorted(d.files))
for k in ("states", "images", "labels"):
    print(k, d[k].dtype, d[k].shape)
print(repr(float(d["states"][3, 2])), repr(float(d["labels"][4, 1])), repr(float(d["images"][2, 1, 3])))
"#;
        let out = std::process::Command::new("python3")
            .args(["-c", script, path.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "['images', 'labels', 'states']");
        assert_eq!(lines[1], "states float64 (5, 4)");
        assert_eq!(lines[2], "images float32 (5, 4, 6)");
        assert_eq!(lines[3], "labels float64 (5, 2)");
        let vals: Vec<f64> = lines[4].split(' ').map(|v| v.parse().unwrap()).collect();
        assert_eq!(vals[0], ds.state(3).unwrap()[2]);
        assert_eq!(vals[1], ds.label(4).unwrap()[1]);
        assert_eq!(vals[2], ds.image(2).unwrap()[6 + 3] as f64);
    }

    #[test]
    fn bad_inputs_are_rejected() {
        assert!(PerceptionDataset::new(0, 1, 1, 1, vec![], vec![], vec![]).is_err());
        assert!(matches!(
            PerceptionDataset::new(2, 1, 1, 1, vec![0.0; 4], vec![0.0; 2], vec![0.0; 3]),
            Err(VisionError::DimensionMismatch { .. })
        ));
        let cam = small_camera(0.0);
        let c = DMatrix::zeros(3, 4);
        assert!(PerceptionDataset::render(&cam, &states(), &c, 0).is_err());
        let empty = PerceptionDataset::render::<4>(&cam, &[], &position_matrix(), 0).unwrap();
        assert!(empty.is_empty());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.npz");
        empty.save_npz(&path).unwrap();
        assert_eq!(PerceptionDataset::load_npz(&path).unwrap(), empty);
        let junk = dir.path().join("junk.npz");
        std::fs::write(&junk, b"not a zip").unwrap();
        assert!(matches!(
            PerceptionDataset::load_npz(&junk),
            Err(VisionError::Npz { .. })
        ));
    }
}
