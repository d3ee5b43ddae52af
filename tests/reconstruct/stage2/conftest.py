"""The scene of the stage-2 tests: 12 exact touches of a sphere off the origin."""

from __future__ import annotations

import pytest
from analytic_touches import SENSOR, sphere_touches
from stage2_scene import CENTRE, R

from reconstruct.observations import TactileObservations


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, CENTRE, k=12), SENSOR.to_dict())
