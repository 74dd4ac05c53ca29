"""Scripted closed-loop experts that generate demonstrations (`latentfb-collect`).

An expert maps the env's flat state (the array LeRobot stores as `observation.state`, followed by
`observation.environment_state` where the env has one) to an action; a
`task_conditioned` one also reads the episode's task string (`act(task, state)`), for envs whose sub-envs share
one state space but not one expert (LASA's patterns).
`EXPERTS` maps an env type (`--env.type`) to a factory that builds the expert from the env config, so
other envs' experts (e.g. MetaWorld's shipped `metaworld.policies`) can plug in. An expert that needs more
than the observed state (MetaWorld's camera env observes 4 of its 39 state dims) also has
`for_env(sub_env) -> Expert`, which `latentfb-collect` calls once per sub-env.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from lerobot.envs.configs import EnvConfig

from lerobot_latentfb.envs.fetch_push import GRIPPER_CLOSED, join_split_state
from lerobot_latentfb.envs.lasa_data import TRAIN_DEMOS, check_patterns, demo_frames, read_demos
from lerobot_latentfb.errors import LatentFBError

Expert = Callable[[np.ndarray], np.ndarray]

ACTION_SCALE = 0.05  # FetchPush moves the gripper target by 0.05 m per unit of action
FETCH_PUSH_MODES = ("hold", "push", "approach")  # FetchPushExpert.mode: at the goal, pushing, getting behind the block


@dataclass
class FetchPushExpert:
    """Push the block to the goal: a switching feedback controller with three modes.

    - approach: go to a point `behind` m behind the block on the block->goal line, at block height;
      when the straight path would hit the block, travel `clearance` m above it and descend at the point;
    - push: move along the line with a clipped proportional law on the block's distance to the goal,
      correcting the lateral offset so the push goes through the block's centre;
    - hold: stop once the block is within `hold_radius` of the goal (success needs it there at the end).
    The mode is a function of the observation only (no memory): drifting off the line re-approaches.
    """

    behind: float = 0.06
    clearance: float = 0.07
    hold_radius: float = 0.02
    push_gain: float = 8.0  # push speed in action units per m of block-goal distance
    max_push: float = 0.4
    max_move: float = 1.0
    line_tolerance: float = 0.015  # max lateral / vertical offset from the push line
    use_gripper: bool = False  # emit the 4-d action (gripper closed) for FetchPushEnvConfig(use_gripper=True)
    state_split: bool = False  # FetchPushEnvConfig(state_split=True): it reads observation.state ⊕ environment_state

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self._move(join_split_state(obs) if self.state_split else obs)
        return np.append(action, np.float32(GRIPPER_CLOSED)) if self.use_gripper else action

    def mode(self, obs: np.ndarray) -> str:
        """The mode the expert acts in at `obs` (one of `FETCH_PUSH_MODES`): the branch `__call__` takes."""
        return self._mode(join_split_state(obs) if self.state_split else obs)[0]

    def _mode(self, obs: np.ndarray) -> tuple[str, np.ndarray, float, np.ndarray]:
        """(mode, unit block→goal direction u, block–goal distance, the gripper's offset across the push line)."""
        grip, block, goal = obs[0:3], obs[3:6], obs[25:28]
        to_goal = goal[:2] - block[:2]
        dist = float(np.linalg.norm(to_goal))
        if dist < self.hold_radius:
            return "hold", np.zeros(2), dist, np.zeros(2)
        u = to_goal / dist
        rel = grip[:2] - block[:2]
        along = float(rel @ u)  # < 0: the gripper is behind the block
        lateral = rel - along * u
        # Behind the block (but not touching its centre) on the line, at block height: push.
        on_line = np.linalg.norm(lateral) < self.line_tolerance and -2 * self.behind < along < -0.02
        at_height = abs(grip[2] - block[2]) < self.line_tolerance
        return ("push" if on_line and at_height else "approach"), u, dist, lateral

    def _move(self, obs: np.ndarray) -> np.ndarray:
        mode, u, dist, lateral = self._mode(obs)
        if mode == "hold":
            return np.zeros(3, dtype=np.float32)
        if mode == "push":
            return self._push(obs[0:3], obs[3:6], u, dist, lateral)
        return self._approach(obs[0:3], obs[3:6], u)

    def _push(self, grip: np.ndarray, block: np.ndarray, u: np.ndarray, dist: float, lateral: np.ndarray) -> np.ndarray:
        speed = min(self.push_gain * dist, self.max_push)
        xy = u * speed - lateral / ACTION_SCALE
        z = (block[2] - grip[2]) / ACTION_SCALE
        return np.clip(np.array([xy[0], xy[1], z]), -1.0, 1.0).astype(np.float32)

    def _approach(self, grip: np.ndarray, block: np.ndarray, u: np.ndarray) -> np.ndarray:
        target = np.array([*(block[:2] - u * self.behind), block[2]])
        if _segment_distance(block[:2], grip[:2], target[:2]) < self.behind * 0.9:
            # The block is in the way: climb first, then cross above it.
            high = block[2] + self.clearance
            if grip[2] < high - 0.02:
                target = np.array([grip[0], grip[1], high])
            else:
                target[2] = high
        delta = (target - grip) / ACTION_SCALE
        return np.clip(delta, -self.max_move, self.max_move).astype(np.float32)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point p to the segment [a, b] (2-d)."""
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


@dataclass
class MetaWorldExpert:
    """MetaWorld's shipped scripted policy of each task (LeRobot's `TASK_POLICY_MAPPING`), fed the raw 39-d
    MetaWorld state, actions clipped to [-1, 1].

    `for_env(sub_env)` binds it to one LeRobot `MetaworldEnv` (`metaworld` or `metaworld_state`) and reads
    that env's raw state, so it works with the camera env too. Unbound, it acts on a 39-d state of its
    single task (how latentfb-robustness calls an expert on `metaworld_state`).
    """

    tasks: list[str]
    policies: dict[str, Any] = field(init=False)

    def __post_init__(self):
        from lerobot.envs.metaworld import TASK_POLICY_MAPPING  # metaworld is the optional `sim` extra

        self.policies = {task: TASK_POLICY_MAPPING[task]() for task in self.tasks}
        # Its policies warn on every step whose raw response exceeds ±1 ("Constant(s) may be too high"): `act` clips
        # to [-1, 1], as the env does, so the warning only fills our commands' output.
        warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high", module="metaworld")

    def __call__(self, state: np.ndarray) -> np.ndarray:
        if len(self.tasks) != 1 or state.shape != (39,):
            raise LatentFBError(
                "expert input",
                "a 39-d MetaWorld state of a single task",
                f"shape {state.shape} for tasks {self.tasks}",
                "use --env.type=metaworld_state with one --env.task, or bind the expert with for_env()",
            )
        return self.act(self.tasks[0], state)

    def act(self, task: str, raw_state: np.ndarray) -> np.ndarray:
        return np.clip(self.policies[task].get_action(raw_state), -1.0, 1.0).astype(np.float32)

    def for_env(self, env: gym.Env) -> Expert:
        """The expert of `env`'s task; it ignores the observation it is given and reads the raw state."""
        lerobot_env = env.unwrapped
        return lambda _obs: self.act(lerobot_env.task, raw_metaworld_state(lerobot_env._env))


def raw_metaworld_state(mw_env: Any) -> np.ndarray:
    """The 39-d observation the MetaWorld env (SawyerXYZEnv) last returned, without stepping it.

    After a step that is `_last_stable_obs` (step returns a copy of it). Reset does not set it, but there
    `_get_obs()` equals reset's observation: its frame-stacking half is the current frame, as reset sets
    it. `_get_obs()` is not used after a step because it overwrites that previous-frame half.
    """
    return mw_env._get_obs() if mw_env.curr_path_length == 0 else mw_env._last_stable_obs


def metaworld_expert(cfg: EnvConfig) -> MetaWorldExpert:
    """The expert of every task `cfg.task` names (LeRobot's `metaworld` does not know the `mt10` group)."""
    from lerobot.envs.metaworld import DIFFICULTY_TO_TASKS

    from lerobot_latentfb.envs.metaworld import TASK_GROUPS, resolve_tasks

    groups = TASK_GROUPS if cfg.type == "metaworld_state" else DIFFICULTY_TO_TASKS
    return MetaWorldExpert([name for names in resolve_tasks(cfg.task, groups).values() for name in names])


@dataclass
class LasaNearestDemos:
    """LASA's reference policy: its demos are human, so there is no scripted expert, and the reference is the training
    demos themselves as a field. u(x) = the inverse-distance-weighted mean of the next displacements of the `k`
    training frames (demos TRAIN_DEMOS of the episode's pattern) nearest the observed position x.

    A policy with no parameters to train: it tells whether the env's success test can be met by imitating these
    demos from the held-out starts, i.e. whether a head that misses it is undertrained rather than the task broken.
    """

    subsample: int
    k: int = 5  # neighbours (1-NN follows single demos into each other's gaps; 5 averages them)
    task_conditioned: ClassVar[bool] = True
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, init=False, repr=False)

    def __call__(self, state: np.ndarray) -> np.ndarray:
        raise LatentFBError("expert input", "the episode's LASA pattern with the state", f"a state {state.shape} alone",
                            "call act(pattern, state); latentfb-robustness passes the env's task string")  # fmt: skip

    def act(self, task: str, state: np.ndarray) -> np.ndarray:
        if task not in self.frames:  # read once per pattern
            check_patterns([task], "task", "pass the LASA pattern, e.g. 'Angle'")
            pairs = [demo_frames(read_demos(task)[i], self.subsample, False) for i in TRAIN_DEMOS]
            self.frames[task] = (np.concatenate([x for x, _ in pairs]), np.concatenate([u for _, u in pairs]))
        positions, actions = self.frames[task]
        distance = np.linalg.norm(positions - state[:2], axis=1)
        nearest = np.argsort(distance)[: self.k]
        weights = 1.0 / (distance[nearest] + 1e-6)  # mm: an exact hit takes that frame's action
        return (actions[nearest] * weights[:, None]).sum(0).astype(np.float32) / np.float32(weights.sum())


EXPERTS: dict[str, Callable[[EnvConfig], Expert]] = {
    "fetch_push": lambda cfg: FetchPushExpert(
        use_gripper=getattr(cfg, "use_gripper", False), state_split=getattr(cfg, "state_split", False)
    ),
    "metaworld": metaworld_expert,
    "metaworld_state": metaworld_expert,
    "lasa": lambda cfg: LasaNearestDemos(cfg.subsample),
}
