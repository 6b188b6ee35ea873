"""Tasks of our own beside the suite's, for the learning check only: NOT paper tasks.

``reacher_dense`` is reacher_easy (same model, target size, start states and target placement) with
a shaped reward: 1 on the target, as reacher_easy, then a Gaussian fall-off to 0.1 at
``margin`` beyond it, where reacher_easy's reward is 0 off the target. Issue 31 allows the check of
the loop a task that is not the paper's; docs/learning-check.md "reacher_dense" says why this one
was tried (the arm and the target are visible at 48 px, a state-blind policy cannot know where the
target is) and what it measured.

``point_mass_dense`` is point_mass_easy (same dynamics, start states, fixed target at the centre and
control cost) with a shaped reward, a Gaussian fall-off to 0.1 at ``margin`` beyond the target, and
the mass drawn 3x its radius so that it is ~4 px across in a 48 px frame (the suite's ~1.5).
Contacts are off in point_mass's model and its mass is given, so the radius changes the pixels only.
A constant action drives the mass into a corner and the start is uniform over the arena, so no
state-blind policy can hold it near the centre; a policy that sees where it is can
(docs/learning-check.md "point_mass_dense").
"""

from __future__ import annotations

from collections.abc import Callable

from dm_control import suite
from dm_control.rl import control
from dm_control.suite import point_mass, reacher
from dm_control.utils import rewards

REACHER_TIME_LIMIT_S = 20  # reacher_easy's
REACHER_EASY_TARGET_SIZE = 0.05  # reacher_easy's target radius (the suite's _BIG_TARGET)
# 0.05 (one target radius) beyond the target the reward is 0.1; measured on 10-20 episodes
# (docs/learning-check.md): wider margins pay the arm folded at the centre (a constant action) more
REACHER_DENSE_MARGIN = 0.05


class DenseReacher(reacher.Reacher):
    """reacher_easy's task with ``rewards.tolerance(distance, (0, radii), margin)``."""

    def __init__(self, margin: float, random=None) -> None:
        super().__init__(target_size=REACHER_EASY_TARGET_SIZE, random=random)
        self.margin = margin

    def get_reward(self, physics) -> float:
        radii = physics.named.model.geom_size[["target", "finger"], 0].sum()
        return rewards.tolerance(physics.finger_to_target_dist(), (0, radii), margin=self.margin)


POINT_MASS_TIME_LIMIT_S = 20  # point_mass_easy's
POINT_MASS_DRAWN_RADIUS = 0.03  # the suite's is 0.01; drawn only (contacts are disabled in its model)
POINT_MASS_DENSE_MARGIN = 0.1  # 0.1 beyond the target (radius 0.015) the reward is 0.1


class DensePointMass(point_mass.PointMass):
    """point_mass_easy's reward with ``rewards.tolerance(distance, (0, target radius), margin)``."""

    def __init__(self, margin: float, random=None) -> None:
        super().__init__(randomize_gains=False, random=random)
        self.margin = margin

    def get_reward(self, physics) -> float:
        target_size = physics.named.model.geom_size["target", 0]
        near_target = rewards.tolerance(physics.mass_to_target_dist(), (0, target_size), margin=self.margin)
        # point_mass_easy's control cost, unchanged: up to 20% less reward for full actions
        control_reward = rewards.tolerance(
            physics.control(), margin=1, value_at_margin=0, sigmoid="quadratic"
        ).mean()
        return near_target * (4 + control_reward) / 5


def point_mass_dense(
    time_limit: float = POINT_MASS_TIME_LIMIT_S, random=None, environment_kwargs: dict | None = None
) -> control.Environment:
    xml, assets = point_mass.get_model_and_assets()
    suite_geom = b'<geom name="pointmass" type="sphere" size=".01"'
    if suite_geom not in xml:
        raise RuntimeError("dm_control's point_mass.xml changed: its mass geom is not where expected")
    drawn = f'<geom name="pointmass" type="sphere" size="{POINT_MASS_DRAWN_RADIUS}"'.encode()
    physics = point_mass.Physics.from_xml_string(xml.replace(suite_geom, drawn), assets)
    task = DensePointMass(margin=POINT_MASS_DENSE_MARGIN, random=random)
    return control.Environment(physics, task, time_limit=time_limit, **(environment_kwargs or {}))


def reacher_dense(
    time_limit: float = REACHER_TIME_LIMIT_S, random=None, environment_kwargs: dict | None = None
) -> control.Environment:
    physics = reacher.Physics.from_xml_string(*reacher.get_model_and_assets())
    task = DenseReacher(margin=REACHER_DENSE_MARGIN, random=random)
    return control.Environment(physics, task, time_limit=time_limit, **(environment_kwargs or {}))


# (domain, task) -> the factory, called as the suite calls its own: task_kwargs as keywords
CHECK_TASKS: dict[tuple[str, str], Callable[..., control.Environment]] = {
    ("reacher", "dense"): reacher_dense,
    ("point_mass", "dense"): point_mass_dense,
}


def load(domain: str, task: str, task_kwargs: dict | None = None) -> control.Environment:
    """``suite.load`` for the suite's tasks and ours."""
    factory = CHECK_TASKS.get((domain, task))
    if factory is None:
        return suite.load(domain, task, task_kwargs=task_kwargs)
    return factory(**(task_kwargs or {}))
