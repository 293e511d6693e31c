"""The reward terms every env reports in ``info`` (as gymnasium's MuJoCo v5 envs do).

A step's reward is the sum of its terms, each in ``info`` under its own name, so a user can
reweight them or see what a policy earns from each: the criterion gain (``reward_gain``), the
mean gain of the open candidates subtracted as a baseline (``reward_baseline``), the cost of a
measurement (``reward_cost``), the bonus for reaching full rank (``reward_bonus``), the
penalty of an invalid action (``reward_invalid``), and, at the end in accuracy mode, minus the
true accuracy in mm (``reward_accuracy``, which then replaces every other term).
"""

from __future__ import annotations

#: Every term's name, in ``info``; a term an env or a step does not use is 0.
REWARD_TERMS = ("reward_gain", "reward_baseline", "reward_cost", "reward_bonus",
                "reward_invalid", "reward_accuracy")


def reward_info(**terms: float) -> dict[str, float]:
    """All of :data:`REWARD_TERMS` (0 where absent) from the terms given by name.

    Raises
    ------
    ValueError
        A name that is not a reward term.
    """
    unknown = sorted(set(terms) - set(REWARD_TERMS))
    if unknown:
        raise ValueError(f"unknown reward term(s) {unknown}; known: {list(REWARD_TERMS)}")
    return {name: float(terms.get(name, 0.0)) for name in REWARD_TERMS}


def final_terms(terms: dict[str, float], reward: float, accuracy_end: bool
                ) -> dict[str, float]:
    """``terms``, or at the end of an accuracy-mode episode only ``reward_accuracy``."""
    return reward_info(reward_accuracy=reward) if accuracy_end else terms
