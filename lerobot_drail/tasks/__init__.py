"""Tasks of the paper; importing this package registers every task."""

import farama_notifications

# gymnasium-robotics prints a notice about its Adroit envs on import; none of our tasks uses them.
farama_notifications.notifications.pop("gymnasium_robotics", None)

from lerobot_drail.tasks import ant, car_racing, fetch, hand, maze, sine, walker  # noqa: E402, F401
from lerobot_drail.tasks.registry import TaskSpec, UnknownTaskError, get_task, task_names  # noqa: E402

__all__ = ["TaskSpec", "UnknownTaskError", "get_task", "task_names"]
