"""DeepMind Control Suite from pixels: action repeat, frame stack, task camera, seeding.

One env step = ``action_repeat`` simulator steps (frames). Observations are uint8 CHW stacks of the
last ``frame_stack`` RGB frames, oldest first on the channel axis, as in DrQ-v2.

``RenderEffects`` switches MuJoCo's costlier rendering effects off. The default keeps all of them
(dm_control's pixels, as DrQ-v2 and the paper see them); any other setting changes the observations.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

# The rendering backend (MUJOCO_GL) is chosen in shiftnorm/envs/__init__.py, which runs first.
import mujoco
import numpy as np
from dm_control import suite

from shiftnorm.envs import check_tasks
from shiftnorm.paper import PAPER_TASKS

# MuJoCo's state for an exact continuation: time, positions, velocities, activations, the solver's
# warm start, controls and applied forces (mj_getState's mjSTATE_INTEGRATION)
INTEGRATION_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class RenderEffects:
    """Which of MuJoCo's rendering effects are on. All on (the default) = dm_control's own pixels.

    On Mesa's llvmpipe (CPU EGL) shadows cost most of a frame, then reflections and multisampling
    (docs/benchmarks.md). Turning any off changes what the agent sees.
    """

    shadows: bool = True
    reflections: bool = True
    skybox: bool = True
    multisampling: bool = True  # offscreen anti-aliasing: model.vis.quality.offsamples (0 when off)

    def flag_overrides(self) -> dict[str, bool]:
        """dm_control's ``render_flag_overrides`` for the effects switched off (empty by default)."""
        flags = {"shadow": self.shadows, "reflection": self.reflections, "skybox": self.skybox}
        return {name: False for name, on in flags.items() if not on}


@dataclass
class TimeStep:
    """One env step. ``frame`` is the newest RGB frame (3, H, W); ``observation`` the stack."""

    observation: np.ndarray  # uint8 (3 * frame_stack, H, W)
    frame: np.ndarray  # uint8 (3, H, W)
    action: np.ndarray  # float32 (A,): the action that led here; zeros at reset
    reward: float  # summed over the action repeat; 0 at reset
    discount: float  # product over the action repeat; 1 at reset
    first: bool
    last: bool


@dataclass(frozen=True)
class EnvSnapshot:
    """A mid-episode state of a ``DMCPixels`` env (its ``snapshot`` and ``restore``)."""

    physics: np.ndarray  # mj_getState(INTEGRATION_STATE)
    step_count: int  # dm_control's control steps so far: where the time limit ends the episode
    frames: tuple[np.ndarray, ...]  # the frame stack, oldest first


def split_task_name(name: str) -> tuple[str, str]:
    """``cartpole_swingup`` -> (``cartpole``, ``swingup``); ``ball_in_cup_catch`` style names work too."""
    for domain, task in (*suite.ALL_TASKS, *check_tasks.CHECK_TASKS):
        if f"{domain}_{task}" == name:
            return domain, task
    raise ValueError(
        f"unknown task {name!r}: expected a dm_control suite task such as {', '.join(PAPER_TASKS)}"
    )


def num_cameras(name: str) -> int:
    """How many cameras the task's model defines (loads the physics, renders nothing)."""
    domain, task = split_task_name(name)
    return int(check_tasks.load(domain, task).physics.model.ncam)


class DMCPixels:
    """A pixel-only dm_control task with DrQ-v2's action repeat and frame stacking."""

    def __init__(
        self,
        task: str,
        seed: int,
        action_repeat: int = 2,
        frame_stack: int = 3,
        image_size: int = 84,
        camera_id: int = 0,
        render: RenderEffects | None = None,
    ) -> None:
        domain, task_name = split_task_name(task)
        self._env = check_tasks.load(domain, task_name, task_kwargs={"random": seed})
        self.render_effects = render if render is not None else RenderEffects()
        self._flag_overrides = self.render_effects.flag_overrides() or None
        if not self.render_effects.multisampling:
            # read when the offscreen context is created, i.e. at the first render
            self._env.physics.model.vis.quality.offsamples = 0
        self.action_repeat = action_repeat
        self.frame_stack = frame_stack
        self.image_size = image_size
        self.camera_id = camera_id
        spec = self._env.action_spec()
        self.action_shape: tuple[int, ...] = tuple(spec.shape)
        self._action_dtype = spec.dtype
        self._action_min = np.asarray(spec.minimum, dtype=np.float64)
        self._action_max = np.asarray(spec.maximum, dtype=np.float64)
        self.observation_shape = (3 * frame_stack, image_size, image_size)
        self._frames: deque[np.ndarray] = deque(maxlen=frame_stack)
        self._needs_reset = True

    def _render(self) -> np.ndarray:
        pixels = self._env.physics.render(
            height=self.image_size,
            width=self.image_size,
            camera_id=self.camera_id,
            render_flag_overrides=self._flag_overrides,
        )
        return np.ascontiguousarray(pixels.transpose(2, 0, 1))

    def render_view(self, size: int) -> np.ndarray:
        """The current state from the same camera and effects at ``size`` x ``size``, (H, W, 3) uint8:
        for videos. Reads the physics only, so it changes neither the episode nor any RNG."""
        return self._env.physics.render(
            height=size, width=size, camera_id=self.camera_id, render_flag_overrides=self._flag_overrides
        )

    @property
    def steps_per_second(self) -> float:
        """Env steps per second of simulated time: a video at this rate plays in real time."""
        return 1.0 / (self._env.control_timestep() * self.action_repeat)

    def _stack(self) -> np.ndarray:
        return np.concatenate(list(self._frames), axis=0)

    def reset(self) -> TimeStep:
        self._env.reset()
        self._needs_reset = False
        frame = self._render()
        for _ in range(self.frame_stack):  # the first frame fills the stack, as DrQ-v2
            self._frames.append(frame)
        zeros = np.zeros(self.action_shape, dtype=np.float32)
        return TimeStep(self._stack(), frame, zeros, 0.0, 1.0, first=True, last=False)

    def step(self, action: np.ndarray) -> TimeStep:
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode's last step: call reset()")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_shape}")
        env_action = self.to_actuator_range(action)
        reward, discount = 0.0, 1.0
        for _ in range(self.action_repeat):
            ts = self._env.step(env_action)
            # DrQ-v2's bookkeeping: rewards summed, weighted by the discount so far; discounts multiplied.
            reward += (ts.reward or 0.0) * discount
            discount *= ts.discount
            if ts.last():
                break
        frame = self._render()
        self._frames.append(frame)
        self._needs_reset = ts.last()
        return TimeStep(
            self._stack(), frame, action, float(reward), float(discount), first=False, last=ts.last()
        )

    def snapshot(self) -> EnvSnapshot:
        """This mid-episode state, to branch the episode from it (``restore``; counterfactual returns,
        scripts/critic_ranking.py): after a restore the same actions give the same rewards and frames,
        bit for bit. The task's RandomState is not in it: only ``reset`` reads it."""
        if self._needs_reset:
            raise RuntimeError("snapshot() outside an episode: call reset() first")
        return EnvSnapshot(
            physics=self._env.physics.get_state(INTEGRATION_STATE),
            step_count=self._env._step_count,  # dm_control has no public accessor for it
            frames=tuple(frame.copy() for frame in self._frames),
        )

    def restore(self, snapshot: EnvSnapshot) -> None:
        """Back to ``snapshot`` (taken on this env), mid-episode."""
        physics = self._env.physics
        physics.set_state(snapshot.physics, INTEGRATION_STATE)
        # dm_control steps Euler tasks from mj_step2, which expects mj_step1's fields current
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        self._env._step_count = snapshot.step_count
        self._env._reset_next_step = False
        self._needs_reset = False
        self._frames.clear()
        self._frames.extend(frame.copy() for frame in snapshot.frames)

    def to_actuator_range(self, action: np.ndarray) -> np.ndarray:
        """The policy's [-1, 1] on this task's actuators (``to_actuator_range`` below)."""
        return to_actuator_range(action, self._action_min, self._action_max).astype(self._action_dtype)

    def random_state(self) -> tuple:
        """The task's RandomState, which alone decides the next reset's initial state."""
        return self._env.task.random.get_state()

    def set_random_state(self, state: tuple) -> None:
        self._env.task.random.set_state(state)

    @property
    def physics(self):  # dm_control's Physics
        return self._env.physics


def to_actuator_range(action: np.ndarray, minimum: np.ndarray, maximum: np.ndarray) -> np.ndarray:
    """The policy's [-1, 1] mapped affinely onto each actuator's [minimum, maximum], as DrQ-v2 does.

    -1 -> minimum, +1 -> maximum, 0 -> the midpoint (quadruped_walk's actuators are not all
    [-1, 1]). Agents and the replay keep the policy's [-1, 1] actions.
    """
    if np.any(np.abs(action) > 1.0 + 1e-6):
        raise ValueError(f"action {action} outside the policy's range [-1, 1]")
    unit = (np.clip(action, -1.0, 1.0).astype(np.float64) + 1.0) / 2.0
    return minimum + unit * (maximum - minimum)
