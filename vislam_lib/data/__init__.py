"""Data: the course's files, trajectory files, the simulator and the lesson datasets."""

from .course_files import (
    EXTRINSIC_CANDIDATES,
    FLIP,
    DataError,
    DataFileNotFound,
    Dataset,
    check_extrinsic,
    extrinsic_candidates,
    frame_to_frame_errors,
    frame_to_frame_pairs,
    load,
    save,
    subsample,
)
from .lesson_sets import load_lesson

__all__ = ["EXTRINSIC_CANDIDATES", "FLIP", "DataError", "DataFileNotFound", "Dataset",
           "check_extrinsic", "extrinsic_candidates", "frame_to_frame_errors",
           "frame_to_frame_pairs", "load", "load_lesson", "save", "subsample"]
