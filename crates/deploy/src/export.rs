//! `controller.npz`: a controller as dense arrays that `numpy.load` reads and
//! `control.ss(A, B, C, D, dt)` (python-control) accepts.
//!
//! Arrays (all `float64`):
//!
//! | name | shape | meaning |
//! |---|---|---|
//! | `A`, `B`, `C`, `D` | `nK x nK`, `nK x p`, `m x nK`, `m x p` | the realisation `xi+ = A xi + B y`, `u = C xi + D y` |
//! | `dt` | `()` | the sampling period, in samples: `1.0` (the matrices are per sample) |
//! | `plant_A`, `plant_B`, `plant_C`, `plant_H` | | the plant `x+ = A x + B u + H w`, `y = C x + e` |
//! | `fir_taps` | `()` (bool) | `true` when the four responses below are stored |
//! | `phi_xw`, `phi_xe`, `phi_uw`, `phi_ue` | `(T+1) x rows x cols` | the FIR taps, index 0 = delay 0 (docs/CONVENTIONS.md) |
//!
//! A reduced controller has no FIR taps: `fir_taps` is `false` and the four tap arrays are
//! absent.

use crate::DeployError;
use ndarray::{Array0, Array2, Array3};
use ndarray_npy::NpzWriter;
use sightline_lti::{Mat, StateSpace};
use sightline_sls::FirResponse;
use std::io::Cursor;

fn arr2(m: &Mat) -> Array2<f64> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)])
}

fn arr3(taps: &[Mat]) -> Array3<f64> {
    let (r, c) = taps.first().map_or((0, 0), |t| t.shape());
    Array3::from_shape_fn((taps.len(), r, c), |(t, i, j)| taps[t][(i, j)])
}

/// The controller as a dense realisation, for [`controller_npz`].
#[derive(Debug, Clone, Copy)]
pub struct DenseRealisation<'a> {
    /// `A_K`.
    pub a: &'a Mat,
    /// `B_K`.
    pub b: &'a Mat,
    /// `C_K`.
    pub c: &'a Mat,
    /// `D_K`.
    pub d: &'a Mat,
}

/// The bytes of `controller.npz` (module docs); `response` is `None` for a reduced controller.
pub fn controller_npz(
    k: DenseRealisation<'_>,
    plant: &StateSpace,
    response: Option<&FirResponse>,
) -> Result<Vec<u8>, DeployError> {
    let mut npz = NpzWriter::new(Cursor::new(Vec::new()));
    let err = |array: &str| {
        let array = array.to_string();
        move |e: ndarray_npy::WriteNpzError| DeployError::Npz {
            array,
            message: e.to_string(),
        }
    };
    for (name, m) in [
        ("A", k.a),
        ("B", k.b),
        ("C", k.c),
        ("D", k.d),
        ("plant_A", plant.a()),
        ("plant_B", plant.b()),
        ("plant_C", plant.c()),
        ("plant_H", plant.h()),
    ] {
        npz.add_array(name, &arr2(m)).map_err(err(name))?;
    }
    npz.add_array("dt", &Array0::from_elem((), 1.0f64))
        .map_err(err("dt"))?;
    npz.add_array("fir_taps", &Array0::from_elem((), response.is_some()))
        .map_err(err("fir_taps"))?;
    if let Some(r) = response {
        for (name, taps) in [
            ("phi_xw", &r.phi_xw),
            ("phi_xe", &r.phi_xe),
            ("phi_uw", &r.phi_uw),
            ("phi_ue", &r.phi_ue),
        ] {
            npz.add_array(name, &arr3(taps)).map_err(err(name))?;
        }
    }
    let cursor = npz.finish().map_err(err("finish"))?;
    Ok(cursor.into_inner())
}
