"""The scene: a tree or forest, its wind, its dynamics and its leaves, advanced in time.

- :mod:`~treesway.scene.scene`: :class:`Scene` (build, advance, read) and
  :func:`warm_up` (compile or load the kernels once);
- :mod:`~treesway.scene.file`: scene files (TOML: trees, a forest, wind,
  dynamics, camera; ``docs/scene-format.md``);
- :mod:`~treesway.scene.clip`: a baked clip (every frame's transforms as arrays).
"""

from treesway.scene.clip import Clip
from treesway.scene.scene import Scene, warm_up

__all__ = ["Clip", "Scene", "warm_up"]
