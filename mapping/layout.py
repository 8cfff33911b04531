"""Named fields of a flat array that compiled kernels keep their state or constants in.

A layout is declared once, as fields ``name=size`` in order: each field starts where the one
before it ends, so the fields never overlap and leave no gap, and ``SIZE`` is the total. A
field may be a layout itself (nesting): its fields appear flattened as ``outer_inner``,
shifted by where the outer field starts, so state that one part keeps inside another's array
is one composition instead of offset arithmetic across files::

    MX = layout("MX", p=3, v=3)              # MX.p == 0, MX.v == 3, MX.SIZE == 6
    DS = layout("DS", mech=MX, clock=1)      # DS.mech_v == 3, DS.clock == 6, DS.SIZE == 7

A layout is an instance of a generated named tuple of ints (the offsets, then ``SIZE``).
numba freezes a named tuple that a kernel reads from its module's globals as a constant, so
``x[MX.v + 1]`` in a kernel compiles to ``x[4]`` (no record dtype: those cost a wrapper at
every kernel call and fix the array's length, where a layout's array may go on past
``SIZE``). The Python side reads a field by name through ``MX.slices.v`` (a slice) and builds
a constants array by name with :meth:`Layout.pack`.

A field may be empty (size 0): its offset is where the next field starts. An empty last
field is a tail, of any length, after ``SIZE``: its offset is ``SIZE`` and the array is made
longer (``new(extra=...)``), as a side's passivity state ends in the plans of its latency::

    MT = layout("MT", tank=1, plans=0)       # MT.plans == MT.SIZE == 1

A layout extends another with :meth:`Layout.extend` (the other's fields first, at their
offsets, then the new ones: a kernel shared by both reads either), unless the other ends in
a tail. By name, :meth:`Layout.offset` gives a field's offset, :meth:`Layout.view` its
elements of an array, :meth:`Layout.run` one view over consecutive one-element fields (read
with one ``tolist``) and :meth:`Layout.new` a zero state with fields set.

The offsets count elements of the array's first axis: a layout of a 2-d array names rows.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Field", "Layout", "layout"]


class Field(NamedTuple):
    """One field of a layout: where it starts, how long it is, the layout it nests (if any)."""

    name: str
    offset: int
    size: int
    nested: Layout | None


class Layout(tuple):
    """Base of the generated layouts (see the module docstring); made by :func:`layout`."""

    __slots__ = ()
    #: the fields as declared, in order (nested layouts not flattened)
    fields: tuple[Field, ...] = ()
    #: a named tuple of the slice of every field, nested ones flattened as ``outer_inner``
    slices: Any = None

    #: the number of elements the fields take (a field of every generated layout)
    SIZE: int = 0

    def pack(self, **values: Any) -> np.ndarray:
        """A new float64 array of SIZE with every element set by exactly one of ``values``
        (field name → number or sequence of the field's size); ValueError otherwise."""
        out = np.zeros(self.SIZE)
        covered = np.zeros(self.SIZE, dtype=np.int64)
        for name, value in values.items():
            sl = self._slice(name)
            v = np.asarray(value, dtype=np.float64).ravel()
            if v.size != sl.stop - sl.start:
                raise ValueError(f"{type(self).__name__}.{name} holds {sl.stop - sl.start} "
                                 f"values, got {v.size}")
            out[sl] = v
            covered[sl] += 1
        if (covered != 1).any():
            bad = sorted({f.name for f in self.fields
                          if (covered[f.offset:f.offset + f.size] != 1).any()})
            raise ValueError(f"{type(self).__name__}.pack: fields not set exactly once: {bad}")
        return out

    def offset(self, name: str) -> int:
        """The offset of the field ``name`` (nested ones flattened: ``tank_level``)."""
        return self._slice(name).start

    def view(self, state: np.ndarray, name: str) -> np.ndarray:
        """The elements of the field ``name`` of ``state`` (a view)."""
        return state[self._slice(name)]

    def new(self, extra: int = 0, values: Mapping[str, Any] | None = None) -> np.ndarray:
        """A zero float64 array of SIZE + ``extra`` (the tail's length) with ``values``
        (field name → number, or a sequence of the field's size) set."""
        out = np.zeros(self.SIZE + extra)
        for name, value in (values or {}).items():
            out[self._slice(name)] = value
        return out

    def run(self, state: np.ndarray, *names: str) -> np.ndarray:
        """The view of ``state`` over the fields ``names``, which must be consecutive
        one-element fields in this order; ValueError otherwise."""
        start = self.offset(names[0])
        spans = [(sl.start, sl.stop) for sl in map(self._slice, names)]
        if spans != [(start + i, start + i + 1) for i in range(len(names))]:
            raise ValueError(f"{type(self).__name__}: {', '.join(names)} are not consecutive "
                             "one-element fields")
        return state[start:start + len(names)]

    def extend(self, name: str, **sizes: int | Layout) -> Layout:
        """The layout ``name`` of this one's fields, at their offsets, then ``sizes``
        (as :func:`layout`); ValueError if this one ends in a tail or a name repeats."""
        if self.fields and self.fields[-1].size == 0:
            raise ValueError(f"{type(self).__name__} ends in {self.fields[-1].name}, a tail "
                             "of any length")
        own = {f.name: f.size if f.nested is None else f.nested for f in self.fields}
        if repeated := sorted(own.keys() & sizes.keys()):
            raise ValueError(f"layout {name}: {type(self).__name__} already has {repeated}")
        return layout(name, **own, **sizes)

    def _slice(self, name: str) -> slice:
        """The slice of the field ``name``; ValueError if there is none."""
        if name not in self.slices._fields:
            raise ValueError(f"{type(self).__name__} has no field {name!r}")
        return getattr(self.slices, name)


_RESERVED = frozenset(("SIZE", "fields", "slices", "pack", "offset", "view", "new", "run",
                       "extend", "count", "index"))


def _flat(fields: tuple[Field, ...], prefix: str, base: int) -> list[tuple[str, int, int]]:
    """(name, offset, size) of every field and of the fields nested in it, flattened."""
    out: list[tuple[str, int, int]] = []
    for f in fields:
        name = prefix + f.name
        out.append((name, base + f.offset, f.size))
        if f.nested is not None:
            out.extend(_flat(f.nested.fields, name + "_", base + f.offset))
    return out


def layout(name: str, **sizes: int | Layout) -> Layout:
    """The layout ``name`` of the fields ``sizes`` in order: each an element count ≥ 0 or a
    layout to nest (its SIZE elements, its fields flattened as ``field_inner``)."""
    fields, at = [], 0
    for field, size in sizes.items():
        if field in _RESERVED or field.startswith("_"):
            raise ValueError(f"layout {name}: {field!r} cannot name a field")
        nested = size if isinstance(size, Layout) else None
        n = size.SIZE if nested is not None else size
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise ValueError(f"layout {name}: field {field!r} needs a size >= 0, got {size!r}")
        fields.append(Field(field, at, n, nested))
        at += n
    flat = _flat(tuple(fields), "", 0)
    names = [f[0] for f in flat]
    if len(set(names)) != len(names) or "SIZE" in names:
        raise ValueError(f"layout {name}: flattened field names collide: {names}")
    offsets = namedtuple(name, [*names, "SIZE"])
    spans = namedtuple(name + "Slices", names)
    cls = type(name, (offsets, Layout), {
        "__slots__": (), "__module__": __name__, "fields": tuple(fields),
        "slices": spans(*(slice(o, o + n) for _, o, n in flat))})
    return cls(*(o for _, o, _ in flat), at)
