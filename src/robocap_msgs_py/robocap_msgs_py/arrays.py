"""Array type aliases shared by the packages (one definition each)."""

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
"""A float64 numpy array (joint vectors, poses, velocities)."""
