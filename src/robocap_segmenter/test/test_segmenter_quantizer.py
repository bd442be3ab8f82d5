"""K-means quantiser (agreement with scikit-learn, ties, batch invariance) and the elbow rule."""

from itertools import pairwise

import numpy as np
import pytest
from sklearn.cluster import KMeans

from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError
from robocap_segmenter.quantizer import (
    KMeansConfig,
    NearestCentroidQuantizer,
    choose_k_by_elbow,
    elbow_curve,
    fit_kmeans,
)


def _blobs(n_per: int, centres: int, dim: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    means = rng.normal(0.0, 10.0, size=(centres, dim))
    return np.concatenate([m + rng.normal(0.0, 0.5, size=(n_per, dim)) for m in means])


def test_matches_sklearn_predict_on_fitted_model() -> None:
    x = _blobs(40, 6, 22, seed=0)
    km = KMeans(n_clusters=12, n_init=1, random_state=0).fit(x)
    q = NearestCentroidQuantizer(km.cluster_centers_, chunk_size=7)
    test = np.random.default_rng(1).normal(0.0, 10.0, size=(500, 22))
    np.testing.assert_array_equal(q.predict(test), km.predict(test))
    np.testing.assert_array_equal(q.predict(x), km.labels_)
    assert q.predict(test).dtype == np.int64


def _sklearn_with_centres(c: np.ndarray) -> KMeans:
    # Fitting on the centres themselves, initialised at the centres, keeps them exactly.
    km = KMeans(n_clusters=len(c), init=c, n_init=1, max_iter=1).fit(c)
    np.testing.assert_array_equal(km.cluster_centers_, c)
    return km


def test_ties_go_to_the_lowest_index_like_sklearn() -> None:
    c = np.array([[2.0, 2.0], [0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [4.0, 0.0]])
    km = _sklearn_with_centres(c)
    x = np.array([[1.0, 1.0],   # equidistant to 0, 1, 2, 3
                  [1.0, 0.0],   # 1 and 2
                  [3.0, 0.0],   # 2 and 4
                  [1.0, 2.0],   # 0 and 3
                  [2.0, 1.0],   # 0 and 2
                  [0.5, 0.5]])  # only 1
    q = NearestCentroidQuantizer(c)
    assert q.predict(x).tolist() == [0, 1, 2, 0, 0, 1]
    np.testing.assert_array_equal(q.predict(x), km.predict(x))


def test_single_frame_equals_batch() -> None:
    c = np.random.default_rng(2).normal(size=(150, 22))
    x = np.random.default_rng(3).normal(size=(300, 22)).astype(np.float32)
    q = NearestCentroidQuantizer(c)
    batch = q.predict(x)
    single = np.array([q.predict(x[i:i + 1])[0] for i in range(len(x))])
    np.testing.assert_array_equal(batch, single)


def test_fit_kmeans_is_seeded_and_validated() -> None:
    x = _blobs(20, 4, 5, seed=4)
    a = fit_kmeans(x, 4, seed=3)
    assert a.shape == (4, 5) and a.dtype == np.float64
    np.testing.assert_array_equal(a, fit_kmeans(x, 4, seed=3))
    with pytest.raises(SegmenterInputError, match="k = 81"):
        fit_kmeans(x, 81, seed=0)
    with pytest.raises(SegmenterInputError, match=r"expected shape \[T, 5\]"):
        NearestCentroidQuantizer(a).predict(np.zeros((3, 4)))
    with pytest.raises(SegmenterStateError, match="centroids"):
        NearestCentroidQuantizer(np.zeros(5))


def test_elbow_picks_the_number_of_blobs() -> None:
    x = _blobs(30, 5, 22, seed=5)
    ks = list(range(1, 16))
    inertias = elbow_curve(x, ks, seed=0, n_init=2, progress=False)
    assert all(b <= a * 1.001 for a, b in pairwise(inertias))
    assert choose_k_by_elbow(ks, inertias) == 5


def test_choose_k_rule_on_hand_curves() -> None:
    assert choose_k_by_elbow([10, 20, 30, 40, 50], [100.0, 20.0, 15.0, 12.0, 10.0]) == 20
    assert choose_k_by_elbow([1, 2, 3], [3.0, 2.0, 1.0]) == 1  # straight line: no knee
    assert choose_k_by_elbow([1, 2, 3], [5.0, 5.0, 5.0]) == 1
    with pytest.raises(SegmenterInputError, match="increasing"):
        choose_k_by_elbow([3, 2, 1], [3.0, 2.0, 1.0])
    with pytest.raises(SegmenterInputError, match=">= 3"):
        choose_k_by_elbow([1, 2], [3.0, 2.0])


def test_kmeans_config_validation() -> None:
    assert KMeansConfig().k == 150
    assert KMeansConfig(k=None).k is None
    with pytest.raises(ValueError, match=r"^k: must be an integer in \[2, 100000\], or None \('elbow'\), got 0$"):
        KMeansConfig(k=0)
    with pytest.raises(ValueError, match="k_range"):
        KMeansConfig(k_range=(10, 5, 20))
    with pytest.raises(ValueError, match="n_init"):
        KMeansConfig(n_init=0)
