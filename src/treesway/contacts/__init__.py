"""Branch-branch contact: branches that stop passing through each other.

Every branch is a **capsule**: its axis segment (base to tip) swept by its
base radius. Two branches that share a joint (parent and child, or two
children of one fork) touch by construction and never collide; neither do
two branches that already overlap at rest (:attr:`Contacts.rest_overlaps`
lists them; the generator leaves none). Any other pair, in one tree or
across the trees of a forest, is in contact when the distance between their
axes falls below ``r_i + r_j + gap``.

Per frame, after the dynamics have stepped (:meth:`Contacts.resolve`)::

    broad phase   a Verlet list: the pairs within r_i + r_j + gap + skin,
                  found on a uniform grid, rebuilt when the two branches
                  that moved most since the last build have together moved
                  more than the skin
    narrow phase  closest points of the two axes (segment-segment); a pair
                  whose closest direction has flipped since the last frame
                  passed through the other inside the frame (tunnelling),
                  and is handled as a deep contact on the side it came from
    projection    the positions u of the branches of both chains (each
                  branch and its ancestors up to the fork they share) are
                  moved, mass-weighted, until the pair is r_i + r_j + gap / 2
                  apart (Gauss-Seidel over the contacts, linearised, then
                  checked on the exact pose)
    velocity      the rates v of the same chains get the impulse that stops
                  the approach along the normal (no bounce) and Coulomb
                  friction along the sliding direction

A branch's state is its tip displacement ``u`` (two bending directions, see
:mod:`treesway.dynamics.kernels`); turning branch ``b`` by ``du`` moves a point ``x``
of its subtree by ``J du``, ``J e = ((a_b x e) x (x - base_b)) / L_b``, and
``J^T`` maps a contact impulse back onto ``u``, so an impulse at a twig is
shared by the limbs that carry it, mass-weighted by ``1 / m_eff`` (all of
them down to the fork in the ``full`` model; in ``paper`` up to the first one
:data:`CHAIN_MASS_RATIO` times heavier than the twig). The
projection moves no velocity and the impulses only remove approach speed
and sliding speed, so the pass cannot add kinetic energy (counted in the
branches' own ``m_eff``: the ``full`` model's coupled inertia is measured in
docs/physics.md, section 6); a tree at rest in
calm air has no contact and stays exactly at rest.

Usage (the Simulator does this when ``DynamicsParams.collisions`` is on)::

    contacts = Contacts(model, ContactParams(), fix_roots=True)
    ...
    sim.step(dt)
    contacts.resolve(sim.state)

All lengths in metres.

The package, one module a concern: ``params`` (:class:`ContactParams` and
the constants), ``capsules`` (the capsule queries: :func:`capsule_pairs`,
:func:`closest_points`, :func:`rest_overlaps`, ...), ``tree`` (the pass of
one tree, :class:`Contacts`), ``forest`` (the pass of a forest,
:class:`ForestContacts`, and :func:`make_contacts`) and ``kernels`` (the
compiled code, all of it: numba's cache does not see edits to jitted helpers
in other files).
"""

# (``_name as _name``: private names that other modules and the tests reach
# through the package -- the kernels treesway.scene checks numba's cache for,
# and the broad phase's helpers)
from .capsules import (
    F64,
    I64,
    capsule_pairs,
    closest_points,
    contact_pairs_reference,
    rest_overlaps,
    segment_distances,
)
from .capsules import _cell_size as _cell_size
from .capsules import _on_axis as _on_axis
from .forest import ForestContacts, make_contacts
from .kernels import FASTMATH
from .kernels import _between_pass as _between_pass
from .kernels import _between_query as _between_query
from .kernels import _contact_pass as _contact_pass
from .kernels import _forest_resolve as _forest_resolve
from .kernels import _grid_pairs as _grid_pairs
from .params import BETWEEN_ROUNDS, BETWEEN_SKIN_FACTOR, CHAIN_MASS_RATIO, MAX_TURN, ContactParams
from .tree import Contacts

__all__ = [
    "BETWEEN_ROUNDS", "BETWEEN_SKIN_FACTOR", "CHAIN_MASS_RATIO", "F64", "FASTMATH", "I64", "MAX_TURN",
    "ContactParams", "Contacts", "ForestContacts", "capsule_pairs", "closest_points", "contact_pairs_reference",
    "make_contacts", "rest_overlaps", "segment_distances",
]
