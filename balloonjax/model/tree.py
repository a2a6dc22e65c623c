"""The one pytree idiom of the package: a frozen dataclass whose fields are JAX leaves.

Every record that crosses ``jit`` / ``vmap`` / ``grad`` (parameters, state, diagnostics, running
summaries, mass properties) is declared with :func:`pytree`. ``meta`` names the fields that set
shapes or trip counts or switch code paths (static, hashed into the compiled program); every other
field is a leaf you may batch or differentiate.

JAX rebuilds instances (``tree_map``, cotangents, ``vmap`` axis trees with ``None`` / int leaves)
without calling ``__init__``, so validation in ``__post_init__`` runs only when a user constructs or
``replace``s a value, never on the placeholders JAX puts in the leaves.
"""

from __future__ import annotations

import dataclasses
import json

import jax

Array = jax.Array  # a traced or concrete float64 array
ArrayLike = jax.typing.ArrayLike  # what a parameter field accepts: a Python float, a NumPy or JAX array


def pytree(cls=None, *, meta: tuple[str, ...] = ()):
    """Make ``cls`` a frozen dataclass registered as a pytree; ``meta`` fields are static."""

    def wrap(c):
        c = dataclasses.dataclass(frozen=True)(c)
        names = [f.name for f in dataclasses.fields(c)]
        unknown = set(meta) - set(names)
        if unknown:
            raise TypeError(f"{c.__name__}: meta fields {sorted(unknown)} are not fields")
        data = [n for n in names if n not in meta]

        def flatten_with_keys(obj):
            return [(jax.tree_util.GetAttrKey(n), getattr(obj, n)) for n in data], tuple(getattr(obj, n) for n in meta)

        def flatten(obj):
            return [getattr(obj, n) for n in data], tuple(getattr(obj, n) for n in meta)

        def unflatten(aux, children):
            obj = object.__new__(c)
            for n, v in zip(data, children, strict=True):
                object.__setattr__(obj, n, v)
            for n, v in zip(meta, aux, strict=True):
                object.__setattr__(obj, n, v)
            return obj

        jax.tree_util.register_pytree_with_keys(c, flatten_with_keys, unflatten, flatten)
        # exported programs (jax.export) may take or return it: static fields as JSON
        jax.export.register_pytree_node_serialization(
            c,
            serialized_name=f"{c.__module__}.{c.__qualname__}",
            serialize_auxdata=lambda aux: json.dumps(list(aux)).encode(),
            deserialize_auxdata=lambda raw: tuple(json.loads(raw)),
        )
        c.__pytree_meta__ = tuple(meta)
        if "replace" not in c.__dict__:
            c.replace = _replace
        return c

    return wrap if cls is None else wrap(cls)


def _replace(self, **changes):
    """Copy with fields replaced (validation runs again)."""
    return dataclasses.replace(self, **changes)


def meta_fields(cls) -> tuple[str, ...]:
    """Names of the static fields of a :func:`pytree` class or instance."""
    return tuple(getattr(cls, "__pytree_meta__", ()))


def data_fields(cls) -> tuple[str, ...]:
    """Names of the leaf (non-static) fields of a :func:`pytree` class or instance."""
    meta = meta_fields(cls)
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in meta)
