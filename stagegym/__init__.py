"""StageGym: multi-stage visual manipulation tasks with stage rewards and demonstrations.

``import stagegym`` registers every task as ``StageGym/<Name>-v0`` without importing any
simulator; a task's simulator is imported when the task is made.

Example:
    >>> import gymnasium as gym, stagegym
    >>> env = gym.make("StageGym/ToyPickPlace-v0")
    >>> obs, info = env.reset(seed=0)
    >>> info["stage"], info["max_stage"], env.unwrapped.num_stages
    (0, 0, 2)
"""

from stagegym.core import StageEnv, stage_reward
from stagegym.errors import SimulatorNotInstalledError, UnknownTaskError
from stagegym.registration import make, register_all, registered_ids
from stagegym.specs import TASKS, TaskSpec, get_spec

__version__ = "0.1.0"

__all__ = [
    "TASKS",
    "SimulatorNotInstalledError",
    "StageEnv",
    "TaskSpec",
    "UnknownTaskError",
    "__version__",
    "get_spec",
    "make",
    "register_all",
    "registered_ids",
    "stage_reward",
]

register_all()
