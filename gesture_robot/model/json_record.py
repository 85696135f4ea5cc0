"""A model's frozen settings as checkpoint metadata (JSON) and back, written once for them all."""

from __future__ import annotations

from dataclasses import asdict
from typing import TYPE_CHECKING, Any, Self

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


class JsonRecord:
    """Mixin for a frozen dataclass kept in a checkpoint's metadata (`Skeleton`, the networks' configs).

    `to_dict` gives its fields in JSON's types (a tuple becomes a list, as JSON would read it back),
    so the metadata a model writes is the metadata it reads; `from_dict` builds it from them again,
    its `__post_init__` turning the lists back into tuples. A missing key takes the field's default.
    """

    def to_dict(self: DataclassInstance) -> dict[str, Any]:
        return {name: list(value) if isinstance(value, tuple) else value for name, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Self:
        return cls(**values)
