"""The scene of the stage-2 tests: 12 exact touches of a sphere off the origin."""

from __future__ import annotations

import numpy as np
import pytest
from analytic_touches import SENSOR, sphere_touches

from reconstruct.observations import TactileObservations

R, CENTRE = 0.05, np.array([0.02, 0.1, -0.03])


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, CENTRE, k=12), SENSOR.to_dict())
