"""What goes into a glTF / VAT / USD export and what came out: light (no pygltflib),
so a caller can build options without loading the glTF toolkit."""

from __future__ import annotations

from dataclasses import dataclass, field

from treesway import geometry

from .skin import DEFAULT_MAX_JOINTS, default_max_joints

RIGS = ("skin", "nodes")
DEFAULT_KEYFRAME_TOLERANCE_M = 5e-4
"""Default keyframe reduction tolerance of the skinned layout, m."""


@dataclass(frozen=True)
class GltfOptions:
    """What goes into the .glb.

    Attributes:
        leaves: include the leaves. Default True.
        flutter_targets: morph targets for the leaf flutter (per tree leaf
            mesh, or per cluster with ``rig="nodes"``), 0 for rigid leaves.
            Default 4.
        tube_sides: vertices per ring of a trunk's tube; two fewer per depth
            level, at least 5 (the renderer's rule). Default 16.
        rig: ``"skin"`` (one skinned mesh per tree and material) or
            ``"nodes"`` (a node and a mesh per branch). Default ``"skin"``.
        max_joints: joint budget per tree (skin, VAT pieces, USD joints).
            Default None: 256 for a model of one tree, 128 per tree in a
            forest (:data:`~treesway.export.skin.DEFAULT_FOREST_MAX_JOINTS`).
        quantize: the skinned layout's compact form (``KHR_mesh_quantization``
            byte morph targets, normals and tangents, 16-bit rotations,
            float positions; see :mod:`treesway.export.quantize`). Default True.
        keyframe_tolerance_m: keyframe reduction of the skinned layout:
            each joint keeps its own key frames, those needed so that no tip
            moves more than this from the file with every keyframe in any
            frame (before quantisation), or none when it holds still to
            within it, m (>= 0; 0 keeps every frame). Default 5e-4 (0.5 mm).
        compress: ``"none"`` or ``"meshopt"`` (``.glb`` only: repacked with
            ``EXT_meshopt_compression`` by gltfpack, see
            :mod:`treesway.export.compress`). Default ``"none"``.
        target: the engine the file is written for
            (:mod:`treesway.export.targets`): ``"houdini"``, ``"unity"`` or
            ``"unreal"`` for a VAT set (the axes, handedness and units of its
            textures and pivots, and an import-settings file), ``"godot"`` for
            a ``.glb`` (Godot 3's fallback: no flutter morph targets, no
            quantisation, whatever ``flutter_targets`` and ``quantize`` say).
            Default None: ``"houdini"`` for a VAT set, nothing for the others.
    """

    leaves: bool = True
    flutter_targets: int = 4
    tube_sides: int = geometry.TRUNK_SIDES
    rig: str = "skin"
    max_joints: int | None = None
    quantize: bool = True
    keyframe_tolerance_m: float = DEFAULT_KEYFRAME_TOLERANCE_M
    compress: str = "none"
    target: str | None = None

    def __post_init__(self) -> None:
        from treesway import validate

        from .targets import ALL

        if self.target is not None and self.target not in ALL:
            raise ValueError(f"target: got {self.target!r}, expected None or one of {', '.join(ALL)}")
        # the command line's bounds (treesway export --flutter-targets, --tube-sides, ...), each value
        # stored as the type it names (a float 4.0 for flutter_targets is 4)
        put = object.__setattr__  # (frozen)
        for name in ("leaves", "quantize"):
            put(self, name, validate.boolean(name, getattr(self, name)))
        put(self, "flutter_targets", validate.integer("flutter_targets", self.flutter_targets, min=0, max=32))
        put(self, "tube_sides", validate.integer("tube_sides", self.tube_sides, min=3, max=64))
        validate.choice("rig", self.rig, RIGS)
        if self.max_joints is not None:
            put(self, "max_joints", validate.integer("max_joints", self.max_joints, min=1, max=65535))
        put(self, "keyframe_tolerance_m", validate.number("keyframe_tolerance_m", self.keyframe_tolerance_m, min=0.0,
                                                          max=1.0, unit="m"))
        validate.choice("compress", self.compress, ("none", "meshopt"))

    def for_model(self, model) -> GltfOptions:
        """These options with the joint budget resolved for ``model`` (see
        ``max_joints``) and the ``godot`` target applied (see ``target``)."""
        from dataclasses import replace

        opt = self
        if opt.target == "godot" and (opt.flutter_targets or opt.quantize):
            from .targets import godot_options

            opt = godot_options(opt)
        return opt if opt.max_joints is not None else replace(opt, max_joints=default_max_joints(model))

    @property
    def joints(self) -> int:
        """The joint budget (after :meth:`for_model`)."""
        return DEFAULT_MAX_JOINTS if self.max_joints is None else int(self.max_joints)


@dataclass
class GltfStats:
    """What was written: counts, the joint budget's error, the flutter's fidelity."""

    rig: str = "skin"
    n_nodes: int = 0
    n_meshes: int = 0
    n_trees: int = 0
    n_joints: list[int] = field(default_factory=list)
    n_branch_nodes: int = 0
    n_leaf_nodes: int = 0
    n_leaf_meshes: int = 0
    """Leaf meshes written (a skinned file: one per individual, copies share it)."""
    n_leaves: int = 0
    n_frames: int = 0
    flutter_targets: int = 0
    flutter_variance_captured: float = float("nan")
    flutter_rms_error_m: float = float("nan")
    tip_error_rms_cm: float = 0.0
    tip_error_max_cm: float = 0.0
    joint_budget_error_rms_cm: float = 0.0
    joint_budget_error_max_cm: float = 0.0
    keyframes_kept: int = 0
    keyframes_total: int = 0
