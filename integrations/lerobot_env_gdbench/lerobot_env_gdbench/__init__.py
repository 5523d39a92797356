"""gdbench inside LeRobot: ``lerobot-eval --env.type=gdbench --env.suite=SUITE --env.task=TASK``.

Importing the package registers :class:`lerobot_env_gdbench.config.GdbenchEnvConfig` as LeRobot's env
type ``gdbench`` (LeRobot's ``register_third_party_plugins`` imports every installed ``lerobot_env_*``
distribution before it parses the command line). :mod:`lerobot_env_gdbench.policy_worker` is the other
direction: the program gdbench's ``lerobot`` policy card starts to run a LeRobot checkpoint.
"""

from lerobot_env_gdbench.config import GdbenchEnvConfig

__all__ = ["GdbenchEnvConfig"]
