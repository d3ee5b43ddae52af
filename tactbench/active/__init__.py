"""Active touch: the benchmark as a Gymnasium environment, and the policies that choose where
to touch.

``import tactbench.active`` registers ``tactbench/ActiveTouch-v0``, so
``gymnasium.make("tactbench/ActiveTouch-v0", shapes="ci")`` works (or, without the import,
``gymnasium.make("tactbench.active:tactbench/ActiveTouch-v0", ...)``).
"""

from __future__ import annotations

import gymnasium

from tactbench.active.env import ENV_ID, ActiveTouchEnv
from tactbench.active.policy import (
    Episode,
    Policy,
    Step,
    installed_policies,
    load_policy,
    run_episode,
)
from tactbench.active.truth import GroundTruthAccess

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="tactbench.active.env:ActiveTouchEnv")

__all__ = ["ENV_ID", "ActiveTouchEnv", "Episode", "GroundTruthAccess",
           "Policy", "Step", "installed_policies", "load_policy", "run_episode"]
