"""What a node takes of one parameter request, decided on plain values (no ROS).

A ``SetParameters`` request (what ``ros2 param load`` and ``ros2 param set`` send) is taken
as one change: its entries are checked and the configuration they give is certified once,
not once per entry (a tuned file's ~90 keys were ~90 certifications on the control thread,
about 1 s with no command). :func:`plan_request` decides, before anything is set:

* a request with more entries than the node has parameters is refused as a whole by its
  size: no configuration has that many keys (1000 entries of one key is a flood, not a
  change);
* an entry naming a parameter the node does not declare is refused, by name;
* an entry for a read-only parameter that holds its current value is a no-op and succeeds
  (a dump of the running node loaded back sets nothing it cannot), one with another value
  is refused;
* an entry whose type is not the parameter's (a statically typed one) is refused, naming
  both types;
* every other entry goes into one batch, set atomically: each of them gets the batch's
  result. A name given twice takes its last value.
"""

from __future__ import annotations

import array
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class RequestPlan:
    """The decision on one request: ``refused`` (a reason) refuses every entry; otherwise
    ``outcomes[i]`` is ``"batch"``, ``"noop"`` or the reason entry ``i`` is refused, and
    ``batch`` the entries to set atomically (index of the value taken for each name)."""

    refused: str | None = None
    outcomes: tuple = ()
    batch: tuple = field(default_factory=tuple)


def _same(a, b) -> bool:
    seq = (list, tuple, array.array)
    if isinstance(a, seq) and isinstance(b, seq):
        return tuple(a) == tuple(b)
    return type(a) is type(b) and a == b


def too_large(n_entries: int, cap: int) -> str | None:
    """Why a request of ``n_entries`` is refused whole by its size (more than ``cap``, the
    node's parameters: no configuration has more), or None. A node asks this before it
    converts a single entry."""
    if n_entries <= cap:
        return None
    return f"request of {n_entries} parameters refused: more than the {cap} this node has (no configuration has more)"


def plan_request(
    entries: Iterable[tuple],
    declared: Mapping[str, tuple],
    max_entries: int | None = None,
) -> RequestPlan:
    """``entries``: (name, value) or (name, value, type) in request order; ``declared``:
    name → (current value, read_only) or (current value, read_only, type) of every
    parameter the node has (type None: any type); ``max_entries``: the most entries a
    request may hold (default: the number of declared parameters). Types are names (the
    caller's, compared as they are)."""
    entries = list(entries)
    refused = too_large(len(entries), len(declared) if max_entries is None else max_entries)
    if refused:
        return RequestPlan(refused=refused)
    last: dict[str, int] = {}
    outcomes: list[str] = []
    for i, (name, value, *given) in enumerate(entries):
        if name not in declared:
            outcomes.append(f"parameter '{name}' is not declared by this node")
            continue
        current, read_only, *typed = declared[name]
        want = typed[0] if typed else None
        got = given[0] if given else None
        if want is not None and got is not None and got != want:
            outcomes.append(f"parameter '{name}' must be of type {want}, got {got} ({value!r})")
            continue
        if read_only:
            if _same(value, current):
                outcomes.append("noop")
            else:
                outcomes.append(
                    f"parameter '{name}' is read-only (it holds {current!r}, the request gives {value!r})"
                )
            continue
        outcomes.append("batch")
        last[name] = i
    return RequestPlan(outcomes=tuple(outcomes), batch=tuple(sorted(last.values())))


SEPARATOR = "."  # between the parts of a parameter name (rclpy's PARAMETER_SEPARATOR_STRING)
DEPTH_RECURSIVE = 0  # ListParameters.Request.DEPTH_RECURSIVE


def list_names(names: Iterable[str], prefixes: list[str], depth: int) -> tuple[list[str], list[str]]:
    """What a ``list_parameters`` request answers, from the node's parameter ``names`` (in
    declaration order): the names under one of ``prefixes`` (all when empty) no more than
    ``depth`` parts below it (any when ``depth`` is 0), and the prefixes of those names, as
    rclpy's ``Node.list_parameters`` answers."""
    if depth < 0:
        raise ValueError(f"depth = {depth}: must be ≥ 0")

    def shallow(s: str) -> bool:
        return s.count(SEPARATOR) < depth

    recursive = not prefixes and depth == DEPTH_RECURSIVE
    out: list[str] = []
    found: list[str] = []
    for name in names:
        if not recursive and not (not prefixes and shallow(name)):
            if not any(
                name == p
                or (
                    name.startswith(p + SEPARATOR)
                    and (depth == DEPTH_RECURSIVE or shallow(name[len(p) + 1 :]))
                )
                for p in prefixes
            ):
                continue
        out.append(name)
        cut = name.rfind(SEPARATOR)
        if cut != -1 and name[:cut] not in found:
            found.append(name[:cut])
    return out, found
