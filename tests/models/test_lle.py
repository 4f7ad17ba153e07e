"""The batched LLE of vision_artic.learning.models.lle against scikit-learn's."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.manifold import LocallyLinearEmbedding

from vision_artic.learning.models import lle


def _curve(n: int, m: int, d: int, seed: int) -> np.ndarray:
    """n noisy points (n, m) on a smooth d-dimensional manifold in m dimensions."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 2.5, (n, d))
    cols = [np.cos(u[:, 0]), np.sin(u[:, 0]), u.sum(axis=1), u[:, 0] ** 2, u[:, -1],
            np.sin(2 * u[:, -1])]
    return np.stack(cols[:m], axis=1) + rng.normal(0, 0.01, (n, m))


CASES = [(method, 150, 6, 1, 12) for method in lle.METHODS]
CASES += [(method, 120, 6, 2, 24) for method in lle.METHODS]
# k not above the feature count: modified LLE's local eigendecompositions (LTSA's
# neighbourhood graph is then disconnected here: its null space is degenerate)
CASES += [("modified", 150, 6, 1, 6)]


@pytest.mark.parametrize(("method", "n", "m", "d", "k"), CASES)
def test_embedding_is_scikit_learns(method: str, n: int, m: int, d: int, k: int) -> None:
    """Same embedding as LocallyLinearEmbedding(eigen_solver="dense") up to each column's
    sign, from its neighbours (k above the feature count: local SVDs; else local
    eigendecompositions)."""
    X = _curve(n, m, d, seed=n + k)
    ref = LocallyLinearEmbedding(n_neighbors=k, n_components=d, method=method, reg=1e-3,
                                 eigen_solver="dense", random_state=0)
    Q_ref = ref.fit_transform(X)
    nbrs = ref.nbrs_.kneighbors(X, n_neighbors=k + 1, return_distance=False)[:, 1:]
    Q = lle.embed(X, nbrs, d, method)
    assert Q.shape == (n, d)
    signs = np.sign(np.sum(Q * Q_ref, axis=0))
    assert np.all(signs != 0)
    np.testing.assert_allclose(Q * signs, Q_ref, atol=1e-7)


def test_points_without_an_almost_null_space_add_nothing() -> None:
    """Modified LLE where some points' almost-null space is empty (s_i = 0: 3 neighbours
    in 3 features): finite, as scikit-learn's."""
    X = _curve(90, 3, 1, seed=93)
    ref = LocallyLinearEmbedding(n_neighbors=3, n_components=1, method="modified",
                                 eigen_solver="dense")
    with np.errstate(all="ignore"):
        assert np.all(np.isfinite(ref.fit_transform(X)))
    nbrs = ref.nbrs_.kneighbors(X, n_neighbors=4, return_distance=False)[:, 1:]
    assert np.all(np.isfinite(lle.embed(X, nbrs, 1, "modified")))


def test_bad_arguments_raise() -> None:
    X = _curve(30, 3, 1, seed=0)
    nbrs = np.tile(np.arange(1, 6), (30, 1))
    with pytest.raises(ValueError, match="unknown LLE method"):
        lle.embed(X, nbrs, 1, "hessian")
    with pytest.raises(ValueError, match="output dimension"):
        lle.embed(X, nbrs, 4, "standard")
    with pytest.raises(ValueError, match="n_neighbors < n_samples"):
        lle.embed(X[:5], nbrs[:5], 1, "standard")
