"""Comparing pytrees leaf by leaf, with the path of the first leaf that differs."""

import jax
import numpy as np


def assert_trees_equal(actual, expected, rows=None, rtol=0.0, atol=0.0):
    """Every leaf of ``actual`` equals the same leaf of ``expected`` (bit for bit by default,
    else within rtol/atol); ``rows`` selects rows of the expected leaves first (a permutation
    or a subset of a batch). Both trees must have the same structure."""
    a_leaves, a_tree = jax.tree_util.tree_flatten_with_path(actual)
    e_leaves, e_tree = jax.tree_util.tree_flatten_with_path(expected)
    assert a_tree == e_tree, f"tree structures differ:\n{a_tree}\n{e_tree}"
    for (path, a), (_, e) in zip(a_leaves, e_leaves, strict=True):
        e = np.asarray(e) if rows is None else np.asarray(e)[rows]
        where = jax.tree_util.keystr(path)
        if rtol == 0.0 and atol == 0.0:
            np.testing.assert_array_equal(np.asarray(a), e, err_msg=where)
        else:
            np.testing.assert_allclose(np.asarray(a), e, rtol=rtol, atol=atol, err_msg=where)
