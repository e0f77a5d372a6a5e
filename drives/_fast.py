"""Fast construction of frozen slotted dataclasses on the per-tick path (private to drives).

A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__``, which costs
about 0.2 µs per field. The per-tick types are built here instead through a *slot twin*: a
plain class with exactly the same ``__slots__``, whose fields are set with ordinary attribute
stores; assigning the finished object's ``__class__`` then turns it into an instance of the
dataclass (CPython allows it between classes of identical layout). The result is
indistinguishable from one built by the dataclass's own constructor: same type, fields,
equality, hash, repr, pickling and immutability.

Only the codecs use this, for values they have computed or validated themselves: the
dataclasses' own constructors (and any ``__post_init__`` validation) stay the public way in.
"""

from __future__ import annotations

from typing import Any


def slot_twin(cls: type) -> Any:
    """Return a plain class with ``cls``'s slot layout (see the module docstring).

    Raises:
        TypeError: ``cls`` has no ``__slots__`` of its own, or a layout an instance of the twin
            cannot take on (checked here, once, rather than on the first tick).
    """
    slots = cls.__dict__.get("__slots__")
    if not isinstance(slots, tuple) or cls.__bases__ != (object,):
        raise TypeError(f"{cls.__name__} is not a slotted class deriving from object only")
    twin = type(f"_{cls.__name__}Slots", (), {"__slots__": slots, "__module__": cls.__module__})
    probe = twin()
    for name in slots:
        setattr(probe, name, None)
    probe.__class__ = cls  # TypeError unless the layouts are identical
    return twin
