"""What the HUMS names on each blade set while one rotor state lasts: kinds held, groups
narrowed, no alternation.

The isolation (:mod:`rotor_hums.isolation`) judges each window on its own; a verdict that
followed it window by window would flicker between alike kinds under noise. The naming
memory holds, per blade set, the *named set* (one kind, or the members of an ambiguity
group) from the first finding of the rotor state (the averaging window's restart ends it):

* **held**: a later finding whose kinds lie within the named set (or, once one kind is
  named, that still holds it among its members) names the set again, with its own
  probabilities (a named kind with its own magnitude and location);
* **narrowed**: a group becomes its member ``m`` when ``m`` alone (probability at least
  ``credibility``) is the finding of :data:`NARROW_VERDICTS` successive *fresh* verdicts:
  verdicts on windows that hold no revolution of the window that named the group, nor of
  the previous counted one (disjoint windows, so their noise is independent). A verdict in
  which ``m`` is not named alone starts the count again;
* **widened**: a finding with a kind outside the named set widens it to their union (the
  evidence now points elsewhere too: honest ambiguity).

**Alternation** is a return to a named set the blade set has left within the rotor state
(kind A -> kind B -> kind A, kind -> group -> kind, group -> kind -> group). It is
forbidden: a narrowing or widening that would return to a set named before goes to the
next larger set instead (the union's families, then every kind), or, when that too was
named, keeps the present one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..isolation_types import FAMILY_OF, FAULT_FAMILIES, KIND_ORDER, Finding

__all__ = ["NARROW_VERDICTS", "NamingMemory", "alternations"]

#: fresh verdicts on disjoint windows a member must hold alone (at ``credibility``) for a
#: group to narrow to it: with calibrated probabilities each is wrong at most
#: 1 - credibility (0.1) of the time, independently on disjoint windows, so a narrowing to
#: a wrong member is at most 0.1^3 = 1e-3 likely
NARROW_VERDICTS = 3


@dataclass
class _Named:
    """One blade set's naming in the rotor state."""

    kinds: frozenset
    #: last revolution of the window that named the set (fresh windows start after it)
    named_last_rev: int
    history: list = field(default_factory=list)       # the sets named, in order
    support_kind: str = ""
    support: int = 0
    counted_last_rev: int = -1                        # last revolution of the last counted


def _order(kinds) -> tuple:
    return tuple(sorted(kinds, key=lambda q: KIND_ORDER.get(q, 99)))


class NamingMemory:
    """The named sets of one rotor state, per blade set (module docstring)."""

    def __init__(self) -> None:
        self._named: dict = {}
        #: narrowings made in the rotor state (kind names), for the reports and tests
        self.narrowed: list = []

    def reset(self) -> None:
        """A new rotor state (the averaging window restarted)."""
        self._named = {}
        self.narrowed = []

    def named(self, blades) -> tuple:
        """The kinds named on ``blades`` (catalogue order; empty: none yet)."""
        n = self._named.get(tuple(blades))
        return _order(n.kinds) if n is not None else ()

    def name(self, f: Finding, first_rev: int, last_rev: int, credibility: float) -> Finding:
        """The finding ``f`` of the verdict on the window of revolutions ``first_rev`` to
        ``last_rev``, as the memory names it (module docstring); ``credibility`` the
        isolation's (a kind named alone holds at least this probability)."""
        key = tuple(f.blades)
        n = self._named.get(key)
        kinds = frozenset(f.kinds)
        if n is None:
            self._named[key] = _Named(kinds, last_rev, [kinds])
            return f
        alone = f.kinds[0] if len(f.kinds) == 1 and f.probability >= credibility \
            else ""
        self._count(n, alone, first_rev, last_rev)
        if len(n.kinds) > 1 and n.support >= NARROW_VERDICTS:
            kind = n.support_kind
            if frozenset((kind,)) not in n.history:
                self._move(n, frozenset((kind,)), last_rev)
                self.narrowed.append(kind)
        if kinds <= n.kinds or (len(n.kinds) == 1 and n.kinds <= kinds):
            pass                                             # held
        else:
            self._move(n, self._wider(n, n.kinds | kinds), last_rev)
        return self._show(f, n.kinds)

    # -- the rules ----------------------------------------------------------------------
    @staticmethod
    def _count(n: _Named, alone: str, first_rev: int, last_rev: int) -> None:
        """Count a fresh verdict (disjoint from the naming window and the last counted)."""
        if first_rev <= max(n.named_last_rev, n.counted_last_rev):
            return
        n.counted_last_rev = last_rev
        if alone and alone == n.support_kind:
            n.support += 1
        elif alone and alone in n.kinds:
            n.support_kind, n.support = alone, 1
        else:
            n.support_kind, n.support = "", 0

    @staticmethod
    def _wider(n: _Named, union: frozenset) -> frozenset:
        """The set to widen to: ``union``, else the families of its kinds, else every kind
        of the catalogue; the present set when each was named before."""
        fams = {FAMILY_OF.get(q, "") for q in union}
        family = frozenset(q for fam in fams if fam for q in FAULT_FAMILIES[fam]) | union
        every = frozenset(KIND_ORDER) | union
        for cand in (union, family, every):
            if cand not in n.history:
                return cand
        return n.kinds

    @staticmethod
    def _move(n: _Named, target: frozenset, last_rev: int) -> None:
        if target == n.kinds:
            return
        n.kinds = target
        n.history.append(target)
        n.named_last_rev = last_rev
        n.support_kind, n.support, n.counted_last_rev = "", 0, -1

    @staticmethod
    def _show(f: Finding, kinds: frozenset) -> Finding:
        if len(kinds) == 1:
            return f.as_kind(next(iter(kinds)))
        return f.widened(kinds)


def alternations(named_sets) -> int:
    """Returns, in a sequence of named sets (one blade set, one rotor state; consecutive
    repeats are one naming), to a set left before (the module docstring's alternation)."""
    seen: set = set()
    prev = None
    count = 0
    for s in named_sets:
        s = frozenset(s)
        if s == prev:
            continue
        if s in seen:
            count += 1
        seen.add(s)
        prev = s
    return count
