"""DRAIL and its baselines as a LeRobot extension.

Importing the package registers its tasks, policies, reward models and LeRobot env configs.
"""

from lerobot_drail import tasks  # noqa: F401
from lerobot_drail.policies.bc import configuration_bc  # noqa: F401
from lerobot_drail.policies.diffusion_mlp import configuration_diffusion_mlp  # noqa: F401
from lerobot_drail.policies.ppo import configuration_ppo  # noqa: F401
from lerobot_drail.rewards.diffail import configuration_diffail  # noqa: F401
from lerobot_drail.rewards.drail import configuration_drail  # noqa: F401
from lerobot_drail.rewards.gail import configuration_gail  # noqa: F401
from lerobot_drail.rewards.wail import configuration_wail  # noqa: F401
from lerobot_drail.tasks import lerobot_envs  # noqa: F401  (gym ids + LeRobot EnvConfig types)

__version__ = "0.1.0"
