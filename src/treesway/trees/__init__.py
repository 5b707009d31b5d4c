"""Trees: the generator, the species, the named presets, tree files, what a tree is.

The first floor of the house: it reads only the model, the contact geometry
(to turn apart branches that overlap at rest) and the ground helpers; nothing
here knows of wind, dynamics, scenes or outputs.

- :mod:`~treesway.trees.generate`: the algorithm (:class:`TreeParams`, :func:`generate_tree`);
- :mod:`~treesway.trees.species`: data only (the species' parameters, sources, bands, looks);
- :mod:`~treesway.trees.presets`: the one registry and maker of named trees (:func:`make_tree`);
- :mod:`~treesway.trees.treefile`: a user's skeleton from JSON or npz, and back;
- :mod:`~treesway.trees.info`: counts, size, frequencies (``treesway info``) and the species tables;
- :mod:`~treesway.trees.reference`: the generator as first written, which the fast one must match.
"""

from treesway.trees.generate import TreeParams, generate_tree
from treesway.trees.presets import PRESETS, make_tree

__all__ = ["PRESETS", "TreeParams", "generate_tree", "make_tree"]
