"""The named trees: one registry and one maker.

``PRESETS`` names every tree :func:`make_tree` grows: ``paper`` (the paper's
broadleaf: 1160 branches, 546 leaf-bearing terminal branches, 30 leaves each,
16,380 leaves, 10 m), ``small`` (31 branches, for tests), and the species of
:mod:`treesway.trees.species` (``conifer``, ``broadleaf``, ``birch``,
``sapling``, ``beech``), each also as ``NAME-leafless`` (the same skeleton, no
leaves)::

    from treesway.trees import make_tree
    tree = make_tree("conifer", seed=3, scale=1.2, overrides={"whorl_spacing_m": 0.4})

Generator parameters of a preset with overrides (:func:`tree_params`), a tree
grown taller (:func:`scaled_params`) and overrides read from a TOML file
(``--tree-params``, :func:`load_tree_params`) live here too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from treesway import validate
from treesway.model import Materials, TreeModel, without_leaves
from treesway.trees.generate import TreeParams, generate_tree
from treesway.trees.species import SPECIES
from treesway.validate import ParameterError

PRESET_PARAMS: dict[str, TreeParams] = {
    "paper": TreeParams(),
    "small": TreeParams(n_terminal=12, n_branch=31, leaves_per_terminal=6, height_m=3.0,
                        tip_diameter_m=0.010),
    **{name: TreeParams(**sp.generator_kwargs()) for name, sp in SPECIES.items()},
}
"""The generator parameters of each preset, by name (without ``-leafless``)."""

PRESETS = tuple(x for name in PRESET_PARAMS for x in (name, f"{name}-leafless"))
"""Every name :func:`make_tree` takes."""


def make_tree(name: str, seed: int = 0, scale: float = 1.0, overrides: Mapping[str, Any] | None = None,
              planes_per_cluster: int = 1, *, where: str = "") -> TreeModel:
    """One individual of a species or preset.

    Args:
        name: a name of :data:`PRESETS` (``paper``, ``conifer``,
            ``birch-leafless``, ...).
        seed: which individual (>= 0). Default 0.
        scale: size factor, > 0.05 and <= 20 (see :func:`scaled_params`).
            Default 1.
        overrides: generator parameters to change (see :func:`apply_overrides`).
            Default none.
        planes_per_cluster: leaf-cluster planes per terminal branch, 1-30: each
            cluster split by leaf azimuth (the paper's future work; same
            leaves, same total area). Default 1 (the paper; an
            ``overrides["planes_per_cluster"]`` applies when this is 1).
        where: prefix of error messages (e.g. the file the overrides came from).

    Returns:
        the tree, standing at the origin. Its ``tree_name`` is the preset name
        without ``-leafless`` (a species name: the renderer picks its leaf look
        by it), with ``-leafless`` for the leafless variant.

    Raises:
        ParameterError: an unknown name, override or out-of-range value, naming it.
    """
    k = validate.integer("planes per cluster", planes_per_cluster, min=1, max=30)
    if k != 1:
        overrides = {**(overrides or {}), "planes_per_cluster": k}
    p = tree_params(name, overrides, scale, where=where)
    seed = validate.integer("tree seed", seed, min=0)
    base = name.removesuffix("-leafless")
    model = generate_tree(p, seed=seed, name=base)
    return without_leaves(model, name=name) if name.endswith("-leafless") else model


def tree_params(name: str, overrides: Mapping[str, Any] | None = None, scale: float = 1.0,
                where: str = "") -> TreeParams:
    """The generator parameters of preset ``name`` (a species, ``paper`` or
    ``small``; ``-leafless`` ignored) with ``overrides`` applied (any
    :class:`TreeParams` field; ``materials`` a mapping of :class:`Materials`
    fields) and grown ``scale`` times as tall. Errors name the key; ``where``
    (e.g. a file name) prefixes them."""
    base = validate.choice("preset", name, PRESETS).removesuffix("-leafless")
    p = PRESET_PARAMS[base]
    if overrides:
        tips = overrides.get("n_terminal")
        if isinstance(tips, float) and tips.is_integer():  # (100.0: as the validation takes it)
            tips = int(tips)
        if ("n_branch" not in overrides and isinstance(tips, int) and not isinstance(tips, bool)
                and 1 <= tips <= validate.MAX_BRANCHES and tips != p.n_terminal):
            # the preset's continuation segments in proportion, not its count of branches: 100 tips
            # of a 1,000-tip crown would otherwise carry 1,800 segments in chains (and more tips than
            # the preset's branches allow would be refused for an n_branch the user never set)
            extra = p.n_branch - (2 * p.n_terminal - 1)
            n_branch = 2 * tips - 1 + max(0, round(extra * tips / p.n_terminal))
            if n_branch > validate.MAX_BRANCHES:
                raise ParameterError(f"{where}n_terminal: got {tips}: the tree would have {n_branch} branches (its "
                                     f"forks and the preset's share of continuation segments), expected at most "
                                     f"{validate.MAX_BRANCHES}")
            overrides = {**overrides, "n_branch": n_branch}
        p = apply_overrides(p, overrides, where=where)
    s = validate.number("scale", scale, min=0.05, max=20.0, min_inclusive=False)
    if s != 1.0:
        p = scaled_params(p, s)
    try:
        return p.validated()
    except ParameterError as e:
        raise ParameterError(f"{where}{e}") from None


def scaled_params(p: TreeParams, s: float) -> TreeParams:
    """A tree ``s`` times as tall: height and whorl spacing times ``s``, and
    twig (hence every) diameter times ``s ** 1.5``, so that DBH grows as
    height^1.5 (elastic similarity, McMahon 1973); each twig carries leaf
    area in proportion to its cross-section (the pipe model, Shinozaki et
    al. 1964), so its leaves (blade and petiole) are ``s ** 1.5`` times as
    long and wide, the tree's leaf area ``s ** 3`` times (the same count of leaves: they kept
    their size before, and a conifer at scale 0.1, 1.5 m tall, carried the
    416 m2 of needles of its 15 m self, weighed 167 kg and folded to the
    ground). The generator grows it, so stiffness and mass follow the new
    geometry (the whole tree's first mode falls with size: the broadleaf's
    0.98 / 0.65 / 0.49 / 0.36 Hz at scale 0.1 / 0.5 / 1 / 2; docs/species.md)."""
    k = s**1.5
    biggest = max(p.leaf_length_m, p.leaf_width_m, p.petiole_m) * k
    if biggest > validate.MAX_LEAF_SIZE_M:
        raise ParameterError(f"scale: got {s:g}: the leaves would be {biggest:.3g} m long (they grow as scale^1.5 "
                             f"with their twigs; at most {validate.MAX_LEAF_SIZE_M:g} m), expected at most "
                             f"{(validate.MAX_LEAF_SIZE_M / (biggest / k)) ** (2 / 3):.3g} for this tree")
    return replace(p, height_m=p.height_m * s, whorl_spacing_m=p.whorl_spacing_m * s,
                   tip_diameter_m=p.tip_diameter_m * k, leaf_length_m=p.leaf_length_m * k,
                   leaf_width_m=p.leaf_width_m * k, petiole_m=p.petiole_m * k)


def apply_overrides(p: TreeParams, overrides: Mapping[str, Any], where: str = "") -> TreeParams:
    """``p`` with the given fields replaced; unknown keys and values of the
    wrong kind raise ParameterError naming the key."""
    names = [f.name for f in fields(TreeParams)]
    mat_names = [f.name for f in fields(Materials)]
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        if key == "materials":
            if not isinstance(value, Mapping):
                raise ParameterError(f"{where}materials: got {value!r}, expected a table of "
                                     f"{', '.join(mat_names)}")
            for mk in value:
                if mk not in mat_names:
                    raise ParameterError(f"{where}materials.{mk}: unknown key, expected one of "
                                         f"{', '.join(mat_names)}")
            try:
                changes["materials"] = replace(changes.get("materials", p.materials), **dict(value)).validated()
            except ParameterError as e:
                raise ParameterError(f"{where}materials.{e}") from None
            continue
        if key not in names:
            raise ParameterError(f"{where}{key}: unknown key, expected one of {', '.join(names)}")
        default = getattr(p, key)
        if isinstance(default, bool):
            value = validate.boolean(f"{where}{key}", value, "true or false")  # (a numpy bool taken)
        if isinstance(default, str) and not isinstance(value, str):
            raise ParameterError(f"{where}{key}: got {value!r}, expected a string")
        if isinstance(default, (int, float)) and not isinstance(default, bool) and (
                isinstance(value, (bool, str)) or not isinstance(value, (int, float))):
            raise ParameterError(f"{where}{key}: got {value!r}, expected a number")
        changes[key] = value
    q = replace(p, **changes)
    try:
        return q.validated()
    except ParameterError as e:
        raise ParameterError(f"{where}{e}") from None


MAX_PARAMS_BYTES = 1 << 20
"""The largest ``--tree-params`` file read, bytes."""


def load_tree_params(path, *, name: str = "path") -> dict[str, Any]:
    """The overrides in a TOML file (``--tree-params``): top-level keys are
    TreeParams fields, a ``[materials]`` table holds Materials fields. Keys
    are checked when applied (:func:`apply_overrides`). Errors name the
    argument as ``name`` (the command line passes ``--tree-params``)."""
    import os
    import stat
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:  # opened without blocking, then looked at: a FIFO or a device would wait or never end
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise ParameterError(f"{name}: cannot read {str(path)!r}: {e.strerror or e}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ParameterError(f"{name}: {str(path)!r} is a folder, expected a .toml file")
        raise ParameterError(f"{name}: {str(path)!r} is not a regular file (a pipe, device or socket), "
                             "expected a .toml file")
    with os.fdopen(fd, "rb") as f:
        if st.st_size > MAX_PARAMS_BYTES:
            raise ParameterError(f"{name}: {str(path)!r} is {st.st_size} bytes, expected at most "
                                 f"{MAX_PARAMS_BYTES} (a parameter file is a short list of keys)")
        try:
            text = f.read(MAX_PARAMS_BYTES + 1)
        except OSError as e:
            raise ParameterError(f"{name}: cannot read {str(path)!r}: {e.strerror or e}") from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ParameterError(f"{name}: {str(path)!r} is not valid TOML: {e}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ParameterError(f"{name}: {str(path)!r} is nested too deeply (arrays or tables thousands of "
                             "levels deep); a parameter file is a flat list of keys") from None
