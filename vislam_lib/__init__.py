"""vislam_lib: the library behind the visual-inertial SLAM lesson series.

Modules, one per idea a lesson teaches (arrows point down only):
``lie`` (SO(3)/SE(3)) <- ``camera`` (stereo model) <- ``data``/``sim`` (datasets)
<- ``predict``/``mapping``/``slam`` (the filters) <- ``metrics`` <- ``plot``/``widgets``
<- ``cli``.
"""

__version__ = "0.1.0"
