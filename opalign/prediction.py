"""What a method returns for one scan: part poses, joints and per-point labels (the prediction JSON).

Rotations are proper and map canonical rest-frame points to the scan frame, ``x = R q + t``;
scan-frame metres.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .errors import BadInputError


@dataclass
class PartPose:
    """Pose of one part: rotation (3, 3) float64 and translation (3,) float64, canonical -> scan."""

    label: int
    name: str
    rotation: np.ndarray
    translation: np.ndarray


@dataclass
class JointEstimate:
    """One joint: pivot (3,), unit direction (3,) in the scan frame, state (rad or m from rest)."""

    parent: int
    child: int
    type: str
    pivot: np.ndarray
    direction: np.ndarray
    state: float


@dataclass
class Prediction:
    """What a method found in one scan; serialises to the SPEC section 3 JSON object.

    segmentation (N,) int64: one part label per input point, in input order.
    timing_ms: at least ``total``; methods add their own stages.
    crop: what a scene crop kept (:meth:`opalign.data.crop.CropResult.summary`), or None; the
    JSON holds the key ``crop`` only when it is set.
    """

    category: str
    method: str
    parts: list[PartPose]
    joints: list[JointEstimate]
    segmentation: np.ndarray
    timing_ms: dict[str, float] = field(default_factory=dict)
    scan: str | None = None
    crop: dict | None = None

    @property
    def num_input_points(self) -> int:
        return int(self.segmentation.shape[0])

    def to_dict(self) -> dict:
        """The SPEC section 3 object (plain Python types, ready for ``json.dumps``)."""
        obj = {
            "scan": self.scan,
            "category": self.category,
            "method": self.method,
            "num_input_points": self.num_input_points,
            "parts": [
                {
                    "label": int(p.label),
                    "name": p.name,
                    "rotation": np.asarray(p.rotation, dtype=float).tolist(),
                    "translation": np.asarray(p.translation, dtype=float).tolist(),
                }
                for p in self.parts
            ],
            "joints": [
                {
                    "parent": int(j.parent),
                    "child": int(j.child),
                    "type": j.type,
                    "pivot": np.asarray(j.pivot, dtype=float).tolist(),
                    "direction": np.asarray(j.direction, dtype=float).tolist(),
                    "state": float(j.state),
                }
                for j in self.joints
            ],
            "segmentation": np.asarray(self.segmentation, dtype=np.int64).tolist(),
            "timing_ms": {k: float(v) for k, v in self.timing_ms.items()},
        }
        if self.crop is not None:
            obj["crop"] = self.crop
        return obj

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, obj: dict) -> "Prediction":
        """Inverse of :meth:`to_dict`; raises :class:`BadInputError` on a malformed object."""
        try:
            return cls(
                category=obj["category"],
                method=obj["method"],
                parts=[
                    PartPose(
                        int(p["label"]),
                        p["name"],
                        np.asarray(p["rotation"], dtype=np.float64).reshape(3, 3),
                        np.asarray(p["translation"], dtype=np.float64).reshape(3),
                    )
                    for p in obj["parts"]
                ],
                joints=[
                    JointEstimate(
                        int(j["parent"]),
                        int(j["child"]),
                        j["type"],
                        np.asarray(j["pivot"], dtype=np.float64).reshape(3),
                        np.asarray(j["direction"], dtype=np.float64).reshape(3),
                        float(j["state"]),
                    )
                    for j in obj["joints"]
                ],
                segmentation=np.asarray(obj["segmentation"], dtype=np.int64),
                timing_ms=dict(obj.get("timing_ms", {})),
                scan=obj.get("scan"),
                crop=obj.get("crop"),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a prediction object ({err})") from None

    @classmethod
    def from_json(cls, text: str) -> "Prediction":
        return cls.from_dict(json.loads(text))


__all__ = ["JointEstimate", "PartPose", "Prediction"]
