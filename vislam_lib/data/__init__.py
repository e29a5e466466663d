"""Data: the course's files, trajectory files, the simulator and the lesson datasets.

``dataset`` (the :class:`Dataset` of one drive, :func:`subsample`), ``npz_reader`` and
``npz_writer`` (:func:`load` and :func:`save` of the course's .npz files, CONTRIBUTING.md §2;
``npz_features`` streams their features), ``npy_pickle`` (the newest year's pickled .npy,
read without running pickled code; :func:`load` dispatches by the suffix), ``extrinsic``
(the extrinsic check), ``errors``,
``trajio`` (TUM/KITTI trajectory files), ``sim`` (the simulator), ``lesson_sets`` (the lesson
datasets).
"""

from .dataset import Dataset, subsample
from .errors import DataError, DataFileNotFound
from .extrinsic import (
    CHECK_LIMITS,
    EXTRINSIC_CANDIDATES,
    EXTRINSIC_READINGS,
    FLIP,
    check_extrinsic,
    extrinsic_candidates,
    frame_to_frame_errors,
    frame_to_frame_pairs,
)
from .lesson_sets import load_lesson
from .npz_reader import load
from .npz_writer import save

__all__ = ["CHECK_LIMITS", "EXTRINSIC_CANDIDATES", "EXTRINSIC_READINGS", "FLIP", "DataError",
           "DataFileNotFound", "Dataset", "check_extrinsic", "extrinsic_candidates",
           "frame_to_frame_errors", "frame_to_frame_pairs", "load", "load_lesson", "save",
           "subsample"]
