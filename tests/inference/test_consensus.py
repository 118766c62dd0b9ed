"""The consensus over samples: the spread against a slow reference, and each rule's choice on
cases whose answer is known, invariant to a common rotation and following a reordering."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError, ShapeError
from opalign.inference.consensus import CONSENSUS_RULES, chosen_sample, rotation_spread_deg


def _rotations(seed, K, P):
    return Rotation.random(K * P, random_state=seed).as_matrix().reshape(K, P, 3, 3)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), K=st.integers(1, 6), P=st.integers(1, 3))
def test_the_spread_is_the_mean_part_angle_of_scipy(seed, K, P):
    R = _rotations(seed, K, P)
    reference = np.array([[np.mean([np.degrees((Rotation.from_matrix(R[a, p]).inv() * Rotation.from_matrix(R[b, p]))
                                                .magnitude()) for p in range(P)]) for b in range(K)] for a in range(K)])
    np.testing.assert_allclose(rotation_spread_deg(R), reference, atol=1e-4)


def test_the_spread_of_equal_and_opposite_rotations_is_0_and_180():
    """arccos at its ends: a rotation with itself (round-off may put the cosine past 1) and a
    half turn."""
    R = np.stack([np.eye(3), np.diag([1.0, -1.0, -1.0])])[:, None]
    np.testing.assert_allclose(rotation_spread_deg(np.concatenate([R, R])), [[0, 180, 0, 180], [180, 0, 180, 0],
                                                                            [0, 180, 0, 180], [180, 0, 180, 0]],
                               atol=1e-6)


def _two_agree(seed, P, odd):
    """Three predictions of P parts: two within a few degrees of each other, the one at ``odd``
    a quarter turn away."""
    rng = np.random.default_rng(seed)
    base = _rotations(seed, 1, P)[0]
    small = Rotation.from_rotvec(rng.normal(0, 0.03, (P, 3))).as_matrix()
    quarter = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    R = np.stack([base, small @ base, quarter @ base])
    order = [0, 1, 2]
    order.insert(odd, order.pop(2))
    return R[order]


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), P=st.integers(1, 3), odd=st.integers(0, 2),
       turn=st.integers(0, 2 ** 31 - 1))
def test_the_medoid_is_one_of_the_two_that_agree_whatever_the_common_rotation(seed, P, odd, turn):
    R = _two_agree(seed, P, odd)
    costs = [0.5, 0.4, 0.3]
    chosen = chosen_sample("medoid", R, costs)
    assert chosen != odd
    G = Rotation.random(random_state=turn).as_matrix()
    assert chosen_sample("medoid", G @ R, costs) == chosen


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), K=st.integers(2, 6), data=st.data())
def test_the_cost_rule_takes_the_lowest_cost_and_follows_a_reordering(seed, K, data):
    R = _rotations(seed, K, 2)
    costs = list(np.random.default_rng(seed).permutation(K) / K)
    chosen = chosen_sample("cost", R, costs)
    assert costs[chosen] == min(costs)
    order = data.draw(st.permutations(range(K)))
    assert order[chosen_sample("cost", R[order], [costs[i] for i in order])] == chosen
    if K > 2:  # two predictions tie as each other's medoid, and a tie goes to the earlier
        assert order[chosen_sample("medoid", R[order], costs)] == chosen_sample("medoid", R, costs)


def test_one_keeps_the_first_and_one_prediction_is_kept_by_every_rule():
    R = _two_agree(0, 2, 0)
    assert chosen_sample("one", R, [0.9, 0.1, 0.2]) == 0
    for rule in CONSENSUS_RULES:
        assert chosen_sample(rule, R[:1], [None]) == 0


def test_the_cost_rule_without_a_search_takes_the_medoid():
    R = _two_agree(3, 2, 1)
    assert chosen_sample("cost", R, [None, None, None]) == chosen_sample("medoid", R, [None] * 3) != 1


def test_ties_go_to_the_earlier_sample():
    R = np.broadcast_to(np.eye(3), (3, 2, 3, 3))
    assert chosen_sample("medoid", R, [0.1, 0.1, 0.1]) == 0
    assert chosen_sample("cost", R, [0.2, 0.1, 0.1]) == 1


def test_bad_rules_and_shapes_are_refused():
    R = _rotations(0, 3, 2)
    with pytest.raises(BadInputError, match="mode"):
        chosen_sample("mode", R, [0.1] * 3)
    with pytest.raises(ShapeError):
        chosen_sample("cost", R, [0.1] * 2)
    with pytest.raises(ShapeError):
        rotation_spread_deg(R[0])
