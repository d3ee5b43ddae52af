"""The sphere the stage-2 tests refine (radius and centre, metres)."""

import numpy as np

R, CENTRE = 0.05, np.array([0.02, 0.1, -0.03])
