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
//! | `feedforward` | `()` (bool) | `true` for a two-degree-of-freedom controller (the arrays below are stored) |
//! | `ff_u` | `L x m` | the planned inputs `u_ff(k)` |
//! | `ff_q` | `L x p` | the planned outputs `q(k)` |
//! | `ff_x0` | `n` | the plan's start state (start the plant there) |
//! | `ff_period` | `()` (int64) | `P = L` for a periodic plan, `0` for a plan whose last entry is held |
//!
//! A reduced controller has no FIR taps: `fir_taps` is `false` and the four tap arrays are
//! absent.
//!
//! A two-degree-of-freedom controller applies `u(k) = u_ff(i) + C xi(k) + D (y(k) - q(i))`,
//! `xi(k+1) = A xi(k) + B (y(k) - q(i))`, with `i = k mod P` (`ff_period = P > 0`) or
//! `i = min(k, L - 1)` (`ff_period = 0`) and `k` counted from the start (see
//! `examples/python/load_controller.py`).

use crate::feedforward::FeedforwardSection;
use crate::DeployError;
use ndarray::{Array0, Array1, Array2, Array3};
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
    controller_npz_with_plan(k, plant, response, None)
}

fn rows2(rows: &[Vec<f64>]) -> Array2<f64> {
    let w = rows.first().map_or(0, Vec::len);
    Array2::from_shape_fn((rows.len(), w), |(i, j)| rows[i][j])
}

/// [`controller_npz`] with the feedforward arrays of a two-degree-of-freedom controller
/// (`feedforward = Some`, a validated section; module docs).
pub fn controller_npz_with_plan(
    k: DenseRealisation<'_>,
    plant: &StateSpace,
    response: Option<&FirResponse>,
    feedforward: Option<&FeedforwardSection>,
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
    npz.add_array("feedforward", &Array0::from_elem((), feedforward.is_some()))
        .map_err(err("feedforward"))?;
    if let Some(ff) = feedforward {
        npz.add_array("ff_u", &rows2(&ff.u_ff))
            .map_err(err("ff_u"))?;
        npz.add_array("ff_q", &rows2(&ff.q)).map_err(err("ff_q"))?;
        npz.add_array("ff_x0", &Array1::from_vec(ff.x_start.clone()))
            .map_err(err("ff_x0"))?;
        let period = ff.period.map_or(0i64, |p| p as i64);
        npz.add_array("ff_period", &Array0::from_elem((), period))
            .map_err(err("ff_period"))?;
    }
    let cursor = npz.finish().map_err(err("finish"))?;
    Ok(cursor.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray_npy::NpzReader;

    fn plant() -> StateSpace {
        StateSpace::new(
            Mat::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
            Mat::from_row_slice(2, 1, &[0.0, 1.0]),
            Mat::from_row_slice(1, 2, &[1.0, 0.0]),
            None,
        )
        .unwrap()
    }

    fn bytes(ff: Option<&FeedforwardSection>) -> Vec<u8> {
        let (a, b, c, d) = (
            Mat::from_element(1, 1, 0.5),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, -0.25),
            Mat::from_element(1, 1, 0.0),
        );
        controller_npz_with_plan(
            DenseRealisation {
                a: &a,
                b: &b,
                c: &c,
                d: &d,
            },
            &plant(),
            None,
            ff,
        )
        .unwrap()
    }

    #[test]
    fn the_plan_arrays_read_back() {
        let ff = FeedforwardSection {
            u_ff: vec![vec![1.0], vec![-1.0], vec![0.0]],
            q: vec![vec![0.0], vec![0.0], vec![1.0]],
            period: None,
            x_start: vec![0.0, 0.0],
        };
        let mut npz = NpzReader::new(Cursor::new(bytes(Some(&ff)))).unwrap();
        let flag: Array0<bool> = npz.by_name("feedforward").unwrap();
        assert!(flag[()]);
        let u: Array2<f64> = npz.by_name("ff_u").unwrap();
        assert_eq!(u.shape(), &[3, 1]);
        assert_eq!(u[(1, 0)], -1.0);
        let q: Array2<f64> = npz.by_name("ff_q").unwrap();
        assert_eq!(q[(2, 0)], 1.0);
        let x0: Array1<f64> = npz.by_name("ff_x0").unwrap();
        assert_eq!(x0.to_vec(), vec![0.0, 0.0]);
        let period: Array0<i64> = npz.by_name("ff_period").unwrap();
        assert_eq!(period[()], 0);
        let mut ff = ff;
        ff.period = Some(3);
        let mut npz = NpzReader::new(Cursor::new(bytes(Some(&ff)))).unwrap();
        let period: Array0<i64> = npz.by_name("ff_period").unwrap();
        assert_eq!(period[()], 3);
        let mut npz = NpzReader::new(Cursor::new(bytes(None))).unwrap();
        let flag: Array0<bool> = npz.by_name("feedforward").unwrap();
        assert!(!flag[()]);
        let absent: Result<Array2<f64>, _> = npz.by_name("ff_u");
        assert!(absent.is_err());
    }
}
