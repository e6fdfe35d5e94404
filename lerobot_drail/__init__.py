"""DRAIL and its baselines as a LeRobot extension.

Importing the package registers its tasks, policies, reward models and LeRobot env configs.
"""

from lerobot_drail import tasks  # noqa: F401
from lerobot_drail.policies.ppo import configuration_ppo  # noqa: F401
from lerobot_drail.rewards.drail import configuration_drail  # noqa: F401
from lerobot_drail.tasks import lerobot_envs  # noqa: F401  (gym ids + LeRobot EnvConfig types)

__version__ = "0.1.0"
