"""Read an objnav episode file with habitat-lab's own ObjectNavDatasetV1; print what it saw as JSON.

Run by tests/test_user_cli.py with a Python that has habitat-lab (``OBJNAV_HABITAT_PYTHON``).
habitat-lab's package ``__init__`` imports habitat-sim's compiled modules (``magnum``,
``corrade``, ``habitat_sim``) for its simulator classes, and habitat-sim has no wheel for
this platform. Reading a dataset touches none of them, so when they are missing this
script gives those imports empty placeholder modules; ``ObjectNavDatasetV1.from_json``,
``ObjectGoal`` and ``ObjectGoalNavEpisode`` are habitat-lab's real code.

Usage: python read_with_habitat_lab.py EPISODES.json.gz SCENES_DIR
"""

from __future__ import annotations

import gzip
import importlib.abc
import importlib.machinery
import importlib.util
import json
import sys
import types

SIMULATOR_MODULES = ("magnum", "corrade", "habitat_sim")


class _Anything(type):
    """A placeholder class: any attribute, subscript or union is another placeholder."""

    def __getattr__(cls, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return _placeholder(name)

    def __getitem__(cls, item):
        return cls

    def __or__(cls, other):
        return cls

    __ror__ = __or__


def _placeholder(name: str) -> type:
    return _Anything(name, (), {"__init__": lambda self, *a, **k: None})


class _Module(types.ModuleType):
    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return _placeholder(name)


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in SIMULATOR_MODULES:
            return importlib.machinery.ModuleSpec(name, self, is_package=True)
        return None

    def create_module(self, spec):
        module = _Module(spec.name)
        module.__path__ = []
        return module

    def exec_module(self, module) -> None:
        pass


def main(path: str, scenes_dir: str) -> None:
    if importlib.util.find_spec("habitat_sim") is None:
        sys.meta_path.insert(0, _Finder())
    from habitat.datasets.object_nav.object_nav_dataset import ObjectNavDatasetV1

    dataset = ObjectNavDatasetV1()
    with gzip.open(path, "rt") if path.endswith(".gz") else open(path) as f:
        dataset.from_json(f.read(), scenes_dir=scenes_dir)
    first = dataset.episodes[0]
    goal = first.goals[0]
    print(json.dumps({
        "episodes": len(dataset.episodes),
        "scene_ids": sorted({e.scene_id for e in dataset.episodes}),
        "categories": sorted({e.object_category for e in dataset.episodes}),
        "task_ids": dataset.category_to_task_category_id,
        "goal_keys": sorted(dataset.goals_by_category),
        "first": {"start_position": list(first.start_position), "start_rotation": list(first.start_rotation),
                  "object_category": first.object_category, "goals_key": first.goals_key,
                  "geodesic_distance": first.info["geodesic_distance"],
                  "goal_object_id": goal.object_id, "goal_position": list(goal.position),
                  "view_points": len(goal.view_points),
                  "view_point": list(goal.view_points[0].agent_state.position),
                  "view_rotation": list(goal.view_points[0].agent_state.rotation),
                  "iou": goal.view_points[0].iou},
    }))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
