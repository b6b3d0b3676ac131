"""How large an object graph from a user's file is when walked as a tree: the bound on shared references.

A pickle (through its memo) or a YAML file (through anchors and aliases) can hand back a graph
whose nodes are shared: a list of two references to a list of two references to ... is small in
memory but doubles at every level when anything walks it as a tree (a repr, a deep copy, a config
check). `check_expanded_size` measures that size in time linear in the distinct objects and refuses
graphs above a limit, and cycles.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .errors import InputLimitError


def plain_children(obj: Any) -> tuple | list:
    """The objects a plain container holds (dict keys and values, sequence and set items, slice bounds)."""
    if isinstance(obj, dict):
        return [*obj.keys(), *obj.values()]
    if isinstance(obj, list | tuple | set | frozenset):
        return tuple(obj)
    if isinstance(obj, slice):
        return (obj.start, obj.stop, obj.step)
    return ()


def check_expanded_size(root: Any, limit: int, children: Callable[[Any], tuple | list] = plain_children) -> None:
    """Refuse an object graph that is cyclic or whose walk as a tree visits more than `limit` objects.

    Each container is examined once (a visited set holding its expanded size), so the check itself
    is linear in the number of distinct objects; leaves count one each and are not stored.

    Args:
        children: What an object holds (`plain_children`, or a reader's own that knows more types).

    Raises:
        InputLimitError: A cycle, or an expanded size above `limit`.
    """
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[Any, tuple | list | None]] = [(root, None)]  # (object, its children once expanded)
    while stack:
        obj, held = stack.pop()
        key = id(obj)
        if held is not None:
            on_path.discard(key)
            sizes[key] = 1 + sum(sizes.get(id(child), 1) for child in held)
            if sizes[key] > limit:
                raise InputLimitError(f"the file's objects expand to more than {limit} items when walked "
                                      f"(shared references multiply them)")
        elif key in on_path:
            raise InputLimitError("the file's objects hold a reference cycle")
        elif key not in sizes:
            held = children(obj)
            on_path.add(key)
            stack.append((obj, held))
            stack.extend((child, None) for child in held if id(child) not in sizes and children(child))
