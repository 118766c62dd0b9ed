"""Synthetic single-view scans of articulated objects, written in the OP-Align real-world layout.

    from opalign.data.generate import generate_dataset, generate_scans, validate
    paths = generate_dataset("laptop", 50, "/tmp/l", seed=0)            # files
    for record in generate_scans("oven", 10, split="test"): ...          # in memory
    assert validate(record).ok

Modules: ``meshes`` (primitives), ``objects`` (shape families of each category), ``render``
(camera, raycasting, sensor effects), ``dataset`` (scans, ground truth, files), ``validate``
(independent re-derivation of the ground truth), ``figures`` (pictures for the docs).
"""

from .dataset import (
    SCANS_PER_INSTANCE,
    TEST_FAMILIES_FIRST_INSTANCE,
    TEST_FIRST_INSTANCE,
    VAL_FIRST_INSTANCE,
    default_instances,
    generate_dataset,
    generate_scan,
    generate_scans,
    scan_instance,
    scan_paths,
    scan_relpath,
)
from .objects import ArticulatedObject, JointModel, build_object
from .render import SensorParams
from .validate import ValidationReport, validate, validate_file

__all__ = [
    "ArticulatedObject",
    "JointModel",
    "SCANS_PER_INSTANCE",
    "SensorParams",
    "TEST_FAMILIES_FIRST_INSTANCE",
    "TEST_FIRST_INSTANCE",
    "VAL_FIRST_INSTANCE",
    "ValidationReport",
    "build_object",
    "default_instances",
    "generate_dataset",
    "generate_scan",
    "generate_scans",
    "scan_instance",
    "scan_paths",
    "scan_relpath",
    "validate",
    "validate_file",
]
