"""Bad arrays raise BadInput naming the argument: wrong shape, NaN, wrong dtype, not
C-contiguous, not an array; bad values name their field."""

import numpy as np
import pytest

import sightline
from conftest import paper_waypoint


def _raises(field, **change):
    A, B, C, H = paper_waypoint()
    args = {"A": A, "B": B, "C": C, "H": H}
    args.update(change)
    with pytest.raises(sightline.BadInput) as e:
        sightline.synthesize(args["A"], args["B"], args["C"], args["H"], horizon=10)
    assert e.value.field == field, str(e.value)
    assert str(e.value).startswith(field), str(e.value)
    return str(e.value)


def test_wrong_shape():
    A, B, C, H = paper_waypoint()
    msg = _raises("B", B=np.zeros((3, 2)))
    assert "3 rows, expected 4" in msg
    _raises("A", A=np.zeros((4, 3)))
    _raises("C", C=np.zeros((2, 5)))
    _raises("A", A=np.zeros(4))  # one dimension


def test_nan_and_inf_name_the_entry():
    A, B, C, H = paper_waypoint()
    A2 = A.copy()
    A2[1, 2] = np.nan
    msg = _raises("A", A=A2)
    assert "[1, 2]" in msg and "nan" in msg.lower()
    H2 = H.copy()
    H2[0, 0] = np.inf
    _raises("H", H=H2)


def test_wrong_dtype():
    A, B, C, H = paper_waypoint()
    msg = _raises("C", C=C.astype(np.int64))
    assert "int64" in msg and "float64" in msg
    _raises("B", B=B.astype(np.float32))


def test_non_contiguous():
    A, B, C, H = paper_waypoint()
    wide = np.zeros((4, 8))
    wide[:, ::2] = A
    view = wide[:, ::2]
    assert not view.flags["C_CONTIGUOUS"] and np.array_equal(view, A)
    msg = _raises("A", A=view)
    assert "contiguous" in msg
    _raises("H", H=np.asfortranarray(np.zeros((4, 2)) + H))


def test_not_an_array():
    msg = _raises("A", A="not a matrix")
    assert "ndarray" in msg


def test_lists_are_accepted():
    A, B, C, H = paper_waypoint()
    k = sightline.synthesize(A.tolist(), B.tolist(), C.tolist(), H.tolist(), horizon=10)
    assert k.status == "optimal"


def test_bad_values_name_their_field():
    A, B, C, H = paper_waypoint()
    with pytest.raises(sightline.BadInput) as e:
        sightline.synthesize(A, B, C, H, objective="l2", horizon=10)
    assert e.value.field == "objective"
    with pytest.raises(sightline.BadInput) as e:
        sightline.synthesize(A, B, C, H, horizon=0)
    assert "horizon" in str(e.value)
    with pytest.raises(sightline.BadInput) as e:
        sightline.synthesize(A, B, C, H, horizon=10, Q=-np.eye(4))
    assert "cost.q" in str(e.value)  # the config field behind Q


def test_fit_error_model_bad_arrays():
    x = np.zeros((5, 2))
    e = np.zeros((5, 2))
    with pytest.raises(sightline.BadInput) as err:
        sightline.fit_error_model(x, np.zeros((4, 2)), radius=0.5)
    assert err.value.field == "errors"
    bad = x.copy()
    bad[2, 1] = np.nan
    with pytest.raises(sightline.BadInput) as err:
        sightline.fit_error_model(bad, e, radius=0.5)
    assert err.value.field == "states"
    with pytest.raises(sightline.BadInput) as err:
        sightline.fit_error_model(x, e.astype(np.int32), radius=0.5)
    assert err.value.field == "errors"
    with pytest.raises(sightline.BadInput) as err:
        sightline.fit_error_model(x, e, samples=([0, 9], np.zeros((2, 2)), np.zeros((2, 2))), radius=0.5)
    assert err.value.field == "samples.centers"
    with pytest.raises(sightline.BadInput) as err:
        sightline.fit_error_model(x, e)  # auto radius without the plant and task
    assert err.value.field == "radius"
