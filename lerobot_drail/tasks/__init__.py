"""Tasks of the paper, the generic `gym:<env id>` tasks and the tasks of other installed packages
(the entry-point group `lerobot_drail.tasks`, `lerobot_drail.tasks.plugins`); importing this
package registers them."""

import farama_notifications

# gymnasium-robotics prints a notice about its Adroit envs on import; none of our tasks uses them.
farama_notifications.notifications.pop("gymnasium_robotics", None)

from lerobot_drail.tasks import ant, car_racing, fetch, gym_task, hand, maze, sine, walker  # noqa: E402, F401
from lerobot_drail.tasks.plugins import load_task_plugins  # noqa: E402
from lerobot_drail.tasks.registry import TaskSpec, UnknownTaskError, get_task, task_names  # noqa: E402

# After the built-in tasks, so that a plugin cannot take one of their names.
load_task_plugins()

__all__ = ["TaskSpec", "UnknownTaskError", "get_task", "task_names"]
