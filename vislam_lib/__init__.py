"""vislam_lib: the library behind the visual-inertial SLAM lesson series.

Rooms, each a subpackage; a room imports only the rooms below it (``tests/test_layering.py``
checks this, CONTRIBUTING.md §0 explains it)::

    cli           the `vislam` commands and the jobs they run        imports every room
    lessons       figures, widgets, show_source (draws, no math)     core, data, experiments
    experiments   Monte Carlo, NEES studies, real-data diagnosis     core, data
    data          course files, trajectory files, simulator,         core
                  lesson datasets
    core          the math a lesson teaches: lie, camera, predict,   numpy, scipy
                  mapping, slam (the joint filter), metrics,
                  numdiff, sym3, errors
    course        release, grading helper, notebook execution        no other room

A student reads ``core``; the library exercises are functions there.
"""

__version__ = "0.1.0"
