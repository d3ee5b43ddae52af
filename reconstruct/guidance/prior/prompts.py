"""The prior's prompts: the class prompt of each training category, and the convex-hull one.

Besides the twelve shape categories, the prior's training set may hold ``HULL``: renders of
the convex hulls of the same generators' shapes, captioned "a convex hull of a mug" (class
prompt "a convex hull"). Used as the negative prompt of classifier-free guidance
(``guidance.negative``), they give SDS a direction away from what the touches alone make
(stage 1 starts from the hull of the contact points: a bowl with a lid, a mug without its
hollow) towards the class.
"""

from __future__ import annotations

from tactbench.shapes import PRIOR_CATEGORIES, PRIOR_PROMPTS

HULL = "hull"
HULL_PROMPT = "a convex hull"
DATA_CATEGORIES = (*PRIOR_CATEGORIES, HULL)


def class_prompt(category: str) -> str:
    """The class prompt of a training category ("a mug"; ``HULL``: "a convex hull")."""
    return HULL_PROMPT if category == HULL else PRIOR_PROMPTS[category]


def hull_caption(category: str) -> str:
    """The caption of the convex hull of a ``category`` shape: "a convex hull of a mug"."""
    return f"{HULL_PROMPT} of {PRIOR_PROMPTS[category]}"

