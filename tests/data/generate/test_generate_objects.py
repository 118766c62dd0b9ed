"""The procedural category models: SPEC section 1 layout, canonical frame, opening sign, sizes,
shape families."""

import numpy as np
import pytest

from opalign.categories import CATEGORIES, PRISMATIC, REVOLUTE
from opalign.data.generate.objects import (
    HELD_OUT_FIRST_INSTANCE,
    build_object,
    category_families,
    family_pool,
    instance_family,
)
from opalign.errors import BadInputError

ALL = sorted(CATEGORIES)

# Instances that show every family of every category: each training family twice (no category
# has more than four), each held-out family at least twice (none has more than two).
SAMPLE = [*range(8), *(HELD_OUT_FIRST_INSTANCE + i for i in range(4))]

# The largest extent (metres) of the whole object at rest must lie in these typical ranges.
LARGEST_EXTENT = {
    "laptop": (0.24, 0.43), "suitcase": (0.4, 0.85), "drawer": (0.34, 1.4), "scissors": (0.11, 0.28),
    "basket": (0.17, 0.62), "safe": (0.3, 1.95), "oven": (0.3, 1.15), "washer": (0.6, 1.9),
    "eyeglasses": (0.12, 0.2),
}


def _mean_after(obj, j, state):
    states = np.zeros(len(obj.joints))
    states[j] = state
    return obj.posed_meshes(states)[obj.joints[j].child].vertices


def _opened(category, obj, j, state) -> bool:
    """Did moving joint j by ``state`` from rest open its part, by the category's meaning?"""
    rest = _mean_after(obj, j, 0.0)
    moved = _mean_after(obj, j, state)
    jm = obj.joints[j]
    if category in ("laptop", "suitcase"):
        return moved[:, 1].mean() > rest[:, 1].mean()  # the lid rises
    if category in ("drawer", "safe", "oven", "washer"):
        return moved[:, 2].mean() > rest[:, 2].mean()  # out of the front
    if category == "scissors":
        handle = rest[:, 1] < jm.pivot[1] - 0.02
        return moved[handle, 0].mean() > rest[handle, 0].mean()  # blade B's handle leaves A's
    if category == "basket":
        return np.sign(jm.pivot[2]) * (moved[:, 2].mean() - rest[:, 2].mean()) > 0  # folds outwards
    if category == "eyeglasses":
        return np.abs(moved[:, 0]).mean() < np.abs(rest[:, 0]).mean()  # folds inwards
    raise AssertionError(category)


@pytest.mark.parametrize("category", ALL)
def test_layout_matches_the_category(category):
    cat = CATEGORIES[category]
    for inst in SAMPLE:
        obj = build_object(category, inst)
        assert obj.num_parts == cat.num_parts and len(obj.joints) == cat.num_joints
        for spec, jm in zip(cat.joints, obj.joints):
            assert (jm.parent, jm.child, jm.type) == (spec.parent, spec.child, spec.type)
            assert abs(abs(jm.direction @ np.asarray(spec.axis)) - 1) < 1e-12
            lo, hi = jm.state_range
            if jm.type == REVOLUTE:
                assert (lo, hi) == spec.state_range
        for mesh in obj.parts:
            assert mesh.num_triangles > 0 and np.isfinite(mesh.vertices).all()


@pytest.mark.parametrize("category", ALL)
def test_canonical_origin_is_the_centre_of_the_rest_bounding_box(category):
    obj = build_object(category, 5)
    verts = np.concatenate([m.vertices for m in obj.parts])
    np.testing.assert_allclose((verts.min(0) + verts.max(0)) / 2, 0.0, atol=1e-12)
    np.testing.assert_allclose(obj.part_scales, [np.ptp(m.vertices, axis=0) for m in obj.parts])


@pytest.mark.parametrize("category", ALL)
def test_positive_state_opens_and_negative_does_not(category):
    for inst in SAMPLE:
        obj = build_object(category, inst)
        for j, jm in enumerate(obj.joints):
            step = 0.3 if jm.type == REVOLUTE else 0.05
            assert _opened(category, obj, j, step), f"{category} #{inst} joint {j}: +{step} does not open"
            assert not _opened(category, obj, j, -step), f"{category} #{inst} joint {j}: -{step} opens"


@pytest.mark.parametrize("category", [c for c in ALL if c != "drawer"])
def test_revolute_pivots_sit_on_their_part(category):
    """A hinge runs along the moving part's edge: its pivot is within 2 cm of the part's mesh."""
    for inst in SAMPLE:
        obj = build_object(category, inst)
        for jm in obj.joints:
            verts = obj.parts[jm.child].vertices
            rel = verts - jm.pivot
            off_axis = np.linalg.norm(rel - np.outer(rel @ jm.direction, jm.direction), axis=1)
            assert off_axis.min() < 0.02


@pytest.mark.parametrize("category", ALL)
def test_sizes_are_realistic_and_vary(category):
    lo, hi = LARGEST_EXTENT[category]
    extents = []
    for inst in [*range(12), *(HELD_OUT_FIRST_INSTANCE + i for i in range(6))]:
        verts = np.concatenate([m.vertices for m in build_object(category, inst).parts])
        extents.append(np.ptp(verts, axis=0))
        assert lo <= extents[-1].max() <= hi, (inst, extents[-1])
    extents = np.array(extents)
    # Instances differ in proportions, not only in scale.
    ratios = extents / extents.max(1, keepdims=True)
    assert np.ptp(ratios, axis=0).max() > 0.05


def test_drawer_range_is_eight_tenths_of_its_depth():
    for inst in SAMPLE:
        obj = build_object("drawer", inst)
        jm = obj.joints[0]
        assert jm.type == PRISMATIC and jm.state_range[0] == 0.0
        depth = jm.state_range[1] / 0.8
        z_extent = np.ptp(obj.parts[1].vertices[:, 2])
        assert z_extent - 0.06 <= depth <= z_extent + 1e-9  # handle excluded from the depth
        # Closed: the drawer front is flush with (or overlays) the cabinet front.
        assert obj.parts[1].vertices[:, 2].max() >= obj.parts[0].vertices[:, 2].max() - 0.06


@pytest.mark.parametrize("category", ["safe", "washer"])
def test_both_hinge_sides_occur(category):
    for first in (0, HELD_OUT_FIRST_INSTANCE):
        sides = {np.sign(build_object(category, first + i).joints[0].pivot[0]) for i in range(20)}
        assert sides == {-1.0, 1.0}


def test_the_cabinet_takes_every_drawer_and_door_that_does_not_move():
    """One drawer moves; in a cabinet of several, the moving part is a single drawer, much smaller
    than the cabinet, and the closed drawers and doors around it are cabinet (label 0) meshes."""
    for inst in SAMPLE:
        obj = build_object("drawer", inst)
        cabinet, drawer = (np.ptp(m.vertices, axis=0) for m in obj.parts)
        assert drawer[0] <= cabinet[0] + 1e-9 and drawer[1] < cabinet[1]
        if obj.family in ("apothecary", "kitchen_base", "tool_chest", "filing"):
            assert drawer[1] < 0.6 * cabinet[1], (inst, obj.family)


@pytest.mark.parametrize("category", ALL)
def test_families_are_split_into_training_and_held_out(category):
    families = category_families(category)
    names = [f.name for f in families]
    assert len(set(names)) == len(names)
    train, held = family_pool(families, False), family_pool(families, True)
    assert len(train) >= 3 and len(held) >= 1
    assert all(f.summary for f in families)
    # Ids below HELD_OUT_FIRST_INSTANCE show the training families, in turn; ids above, the held-out ones.
    shown = [instance_family(category, i).name for i in range(2 * len(train))]
    assert shown == [f.name for f in train] * 2
    shown = {instance_family(category, HELD_OUT_FIRST_INSTANCE + i).name for i in range(2 * len(held))}
    assert shown == {f.name for f in held}
    for inst in (0, 1, HELD_OUT_FIRST_INSTANCE):
        assert build_object(category, inst).family == instance_family(category, inst).name


def test_bad_arguments():
    with pytest.raises(BadInputError, match="unknown category"):
        build_object("toaster", 0)
    with pytest.raises(BadInputError, match="instance"):
        build_object("laptop", -1)
