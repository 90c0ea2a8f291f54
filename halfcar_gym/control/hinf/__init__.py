"""H-infinity active suspension with limited state feedback and road preview (paper sections 5-6).

* :mod:`~halfcar_gym.control.hinf.synthesis`: the design, index matrices (Eqs. 26-27), the
  Riccati equations (32) and (35), the gain (31), the filter (33)-(35) and the preview feedforward;
* :mod:`~halfcar_gym.control.hinf.closed_loop`: the stationary rms and PSD of the designed loop
  (Eq. 42);
* :mod:`~halfcar_gym.control.hinf.controller`: :class:`SampledController`, the design run at a
  control period on sampled measurements and preview readings.

The names of ``__all__`` below are the package's interface, used as ``from halfcar_gym.control import
hinf``, ``hinf.design(...)``, ``hinf.closed_loop_rms(...)``, ``hinf.SampledController(...)``; the
submodules' other names are their own helpers.
"""

from halfcar_gym.control.hinf.closed_loop import (
    OUTPUT_NAMES,
    ClosedLoopRMS,
    closed_loop_psd,
    closed_loop_rms,
    loop_matrices,
)
from halfcar_gym.control.hinf.controller import SampledController
from halfcar_gym.control.hinf.synthesis import (
    ADJOINTS,
    FEEDBACKS,
    FILTER_NOISES,
    MEASUREMENT_NAMES,
    HinfController,
    HinfFilter,
    IndexMatrices,
    PreviewFeedforward,
    delayed_noise_term,
    design,
    design_filter,
    gamma_min,
    index_matrices,
    measurement_matrix,
    solve_control_riccati,
    solve_filter_riccati,
)
from halfcar_gym.control.sampling import preview_tracks

__all__ = [
    "IndexMatrices",
    "HinfFilter",
    "HinfController",
    "PreviewFeedforward",
    "ClosedLoopRMS",
    "SampledController",
    "MEASUREMENT_NAMES",
    "OUTPUT_NAMES",
    "ADJOINTS",
    "FILTER_NOISES",
    "FEEDBACKS",
    "index_matrices",
    "measurement_matrix",
    "solve_control_riccati",
    "solve_filter_riccati",
    "delayed_noise_term",
    "design_filter",
    "gamma_min",
    "design",
    "closed_loop_rms",
    "closed_loop_psd",
    "loop_matrices",
    "preview_tracks",
]
