"""The registry of tasks: :func:`get_task` finds the :class:`~specdepth.nets.task.Task` of a
name — "normals", "boundaries", "joint" (:class:`~specdepth.nets.map_task.MapTask`) and
"material" (:class:`~specdepth.nets.material_task.MaterialTask`)."""

from __future__ import annotations

from specdepth.nets import TASKS
from specdepth.nets.map_task import MapTask
from specdepth.nets.material_task import MaterialTask
from specdepth.nets.task import Task

REGISTRY: dict[str, Task] = {name: MapTask(name) for name in TASKS} | {"material": MaterialTask()}


def get_task(name: str) -> Task:
    """The task called ``name``; ValueError for an unknown one."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; one of {', '.join(REGISTRY)}") from None
