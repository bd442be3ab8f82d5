"""Frame vectors and the Standardizer."""

import numpy as np
import pytest

from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError
from robocap_segmenter.frame_features import FRAME_DIM, Standardizer, build_frame_vectors


def test_build_frame_vectors_order_and_dtype() -> None:
    t = 4
    joints = np.arange(t * 9, dtype=np.float64).reshape(t, 9)
    twist = -np.arange(t * 3, dtype=np.float32).reshape(t, 3)
    emb = np.full((t, 10), 0.5, dtype=np.float32)
    x = build_frame_vectors(joints, twist, emb)
    assert x.shape == (t, FRAME_DIM) == (4, 22) and x.dtype == np.float32
    np.testing.assert_array_equal(x[:, :9], joints)
    np.testing.assert_array_equal(x[:, 9:12], twist)
    np.testing.assert_array_equal(x[:, 12:], emb)


def test_shape_errors_name_the_argument() -> None:
    ok_j, ok_t, ok_e = np.zeros((3, 9)), np.zeros((3, 3)), np.zeros((3, 10))
    with pytest.raises(SegmenterInputError, match=r"joints: expected shape \[T, 9\], got \[3, 8\]"):
        build_frame_vectors(np.zeros((3, 8)), ok_t, ok_e)
    with pytest.raises(SegmenterInputError, match=r"twist: expected shape \[T, 3\]"):
        build_frame_vectors(ok_j, np.zeros(3), ok_e)
    with pytest.raises(SegmenterInputError, match="same number of frames"):
        build_frame_vectors(ok_j, ok_t, np.zeros((2, 10)))
    bad = ok_j.copy()
    bad[2, 4] = np.nan
    with pytest.raises(SegmenterInputError, match="joints: row 2, column 4 is not finite"):
        build_frame_vectors(bad, ok_t, ok_e)


def test_standardizer_uses_training_statistics_only() -> None:
    rng = np.random.default_rng(0)
    train = rng.normal(5.0, 2.0, size=(200, 22))
    test = rng.normal(-3.0, 7.0, size=(50, 22))
    s = Standardizer.fit(train)
    np.testing.assert_allclose(s.mean, train.mean(axis=0))
    np.testing.assert_allclose(s.std, train.std(axis=0))
    z = s.transform(test)
    assert z.dtype == np.float32
    np.testing.assert_allclose(z, (test - train.mean(axis=0)) / train.std(axis=0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(s.transform(train).mean(axis=0), 0.0, atol=1e-5)
    # Single frames give the same bits as the batch.
    np.testing.assert_array_equal(np.concatenate([s.transform(test[i:i + 1]) for i in range(50)]), z)


def test_constant_columns_do_not_divide_by_zero() -> None:
    x = np.ones((10, 3))
    x[:, 1] = np.arange(10)
    s = Standardizer.fit(x)
    assert s.std[0] == 1.0 and s.std[2] == 1.0
    assert np.isfinite(s.transform(x)).all()


def test_tensor_round_trip_and_validation() -> None:
    s = Standardizer.fit(np.random.default_rng(1).normal(size=(20, 22)))
    back = Standardizer.from_tensors(s.to_tensors())
    np.testing.assert_array_equal(back.mean, s.mean)
    np.testing.assert_array_equal(back.std, s.std)
    with pytest.raises(SegmenterStateError, match="missing tensor 'std'"):
        Standardizer.from_tensors({"mean": s.to_tensors()["mean"]})
    with pytest.raises(SegmenterStateError, match="std"):
        Standardizer(mean=np.zeros(3), std=np.zeros(3))
    with pytest.raises(SegmenterInputError, match=r"expected shape \[T, 22\]"):
        s.transform(np.zeros((2, 21)))
