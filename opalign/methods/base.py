"""The interface every method implements, and the prediction it returns.

A method is fitted for ONE category (scikit-learn style: the constructor only stores its
parameters, ``fit`` validates and sets learned state whose names end in ``_``, and returns
``self``). ``predict`` takes the object's points in the scan's own frame and units and returns a
:class:`Prediction` in that same frame: normalisation is the method's business, invisible
outside (SPEC section 1). Rotations are proper and map canonical rest-frame points to the scan
frame, ``x = R q + t``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np

from ..categories import Category, get_category
from ..data.scan import Scan
from ..errors import BadInputError
from ..prediction import JointEstimate, PartPose, Prediction


class NotFittedError(BadInputError):
    """``predict`` or ``save`` called on a method that was neither fitted nor loaded."""


class Method(ABC):
    """Base class of every pose-estimation method (the plugin interface).

    Subclasses set the class attribute ``name`` (the name users type after ``--method``) and
    ``min_points`` (fewest object points ``predict`` accepts), and implement ``fit``,
    ``predict``, ``save`` and ``load``. ``predict`` must be deterministic and must not mutate its
    input.
    """

    name: str = ""
    min_points: int = 16

    def __init__(self, category: str):
        self.category = category

    @property
    def category_spec(self) -> Category:
        return get_category(self.category)

    @abstractmethod
    def fit(self, scans: Sequence[Scan]) -> "Method":
        """Learn from training scans of ``self.category`` (each may carry GT); returns self."""

    @abstractmethod
    def predict(self, points: np.ndarray) -> Prediction:
        """Parts, joints and per-point labels of one object.

        points: (N, 3) float, the object's points in the scan frame, metres.
        """

    @abstractmethod
    def save(self, path: str) -> None:
        """Write the fitted state to ``path`` (atomically: temporary file, then rename)."""

    @classmethod
    @abstractmethod
    def load(cls, path: str) -> "Method":
        """Read a method saved by :meth:`save`; :class:`BadInputError` naming ``path`` if unusable."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(category={self.category!r})"


# The prediction types are re-exported: a plugin implements Method and returns a Prediction.
__all__ = ["JointEstimate", "Method", "NotFittedError", "PartPose", "Prediction"]
