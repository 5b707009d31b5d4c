"""The contact pass's parameters: :class:`ContactParams` (what a user sets)
and the module constants."""

from __future__ import annotations

from dataclasses import dataclass

from treesway import validate

CHAIN_MASS_RATIO = 20.0
"""In the ``paper`` model a contact moves the two branches and their
ancestors below the fork they share, each in proportion to ``1 / m_eff``, up
to the first branch of each chain that carries more than this many times the
effective mass of the lighter branch in contact: a twig that touches a limb
gives way, the limb does not. (Meant to leave out shares under 5 %; but the
masses are at each branch's own tip, and an ancestor's lever arm to a contact
further out is longer: in a storm the branches past the cut carried a median
34 % of the contact point's compliance. The ``full`` model's chains run to the
fork, ``Contacts(whole_chains=True)``; docs/physics.md, section 6.)"""


MAX_TURN = 0.1
"""The largest change of a branch's ``u`` in one round of the projection, as a
fraction of its length (about 6 degrees)."""


BETWEEN_SKIN_FACTOR = 2.0
"""The Verlet skin of the list of pairs between trees, in units of
``ContactParams.skin_m`` (0.2 m by default, so 0.4 m): that list is rebuilt
when the two branches of the whole forest that moved most since its build
have together moved more than this, and a larger skin keeps those rebuilds
rare. Only branches near another tree's crown are in it, but in a dense stand
that is many: the 100-tree example forest in the ``full`` model holds about
57,000 candidate pairs between trees (about 40,000 in its trees)."""


BETWEEN_ROUNDS = 2
"""Rounds of narrow phase, projection and pose of the pass between trees in a
frame (the pass in a tree: up to 4). A round poses every tree with a contact
between trees, most of a forest, so a pair that the linearised projection
left a little short is finished in the next frame instead."""


@dataclass(frozen=True)
class ContactParams:
    """Parameters of branch-branch contact (SI units).

    Attributes:
        gap_m: contact reach beyond touching, m: a pair closer than
            ``r_i + r_j + gap_m`` is in contact, and a pair in contact is
            pushed apart to ``r_i + r_j + gap_m / 2``. (A pair that is closer
            than that at rest gets its rest clearance instead, so that no
            pair is in contact at rest.) Default 0.002.
        skin_m: Verlet skin of the broad phase, m: the candidate list holds
            the pairs within ``r_i + r_j + gap_m + skin_m`` and is rebuilt
            when the two branches that moved most since have together moved
            more than ``skin_m``. Larger: fewer rebuilds, more candidates.
            Default 0.2 (the paper tree in the paper's wind: a rebuild every
            100-150 frames).
        friction: Coulomb friction coefficient between branches (bark on
            bark), dimensionless; 0 lets branches slide freely. Default 0.3
            (wood on wood 0.25-0.5).
        iterations: Gauss-Seidel sweeps over the contacts, for the positions
            and for the velocities. Default 8.
    """

    gap_m: float = 0.002
    skin_m: float = 0.2
    friction: float = 0.3
    iterations: int = 8

    def validated(self) -> ContactParams:
        validate.number("gap_m", self.gap_m, min=0.0, max=0.1, unit="m")
        validate.number("skin_m", self.skin_m, min=0.0, min_inclusive=False, max=10.0, unit="m")
        validate.number("friction", self.friction, min=0.0, max=10.0)
        validate.integer("iterations", self.iterations, min=1, max=100)
        return self
