"""The touches the stage-1 tests fit and render: 20 exact touches of a sphere off the origin."""

from __future__ import annotations

import pytest
from analytic_touches import SENSOR, sphere_touches
from sphere_scene import CENTRE, R

from reconstruct.observations import TactileObservations


@pytest.fixture(scope="module")
def obs() -> TactileObservations:
    return TactileObservations.from_touches(sphere_touches(R, CENTRE, k=20), SENSOR.to_dict())
