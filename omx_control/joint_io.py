"""Joint-named vectors in, arrays in a fixed joint order out — with every bad-input case rejected.

Pure (numpy only, no rclpy): nodes pass ``msg.name`` and ``msg.effort`` (or ``position``,
``velocity``) of a ``sensor_msgs/JointState`` and get an (n,) float64 array ordered like the node's
``joints`` parameter, or a `JointInputError` whose ``reason`` is one of the short, fixed strings in
`REASONS` (use it as the key for throttled warnings and rejection counters) and whose message adds
the detail (field, joint, value).

Called at 1–4 kHz, so the common cases stay cheap:
- fast path: ``names`` equal to ``expected`` in order → one list comparison, no dict;
- reordered names: the permutation is cached for the last ordering seen (publishers keep their
  order), so a steady stream of reordered messages also avoids per-call dict building.
Typical cost here: ~1 µs per call for 4 joints with a scalar limit (~2-3 µs with a per-joint one),
fast path or cached permutation.

Hot loops should build one `JointOrder` at start-up and call its methods; `order_joint_values`
is the one-shot convenience form (it builds / caches a `JointOrder` per ``expected``).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Optional, Union

import numpy as np

from omx_control.errors import ConfigError

__all__ = [
    "JointInputError",
    "JointOrder",
    "REASONS",
    "order_joint_values",
    "order_optional_values",
]

ArrayLike = Union[Sequence[float], np.ndarray]
Limit = Union[None, float, Sequence[float], np.ndarray]

#: The fixed short reasons a JointInputError can carry (``err.reason``).
EMPTY = "empty message"
LENGTH = "length mismatch"
NON_FINITE = "NaN or inf value"
UNKNOWN = "unknown joint name"
MISSING = "missing joint name"
DUPLICATE = "duplicate joint name"
MAGNITUDE = "absurd magnitude"
REASONS = (EMPTY, LENGTH, NON_FINITE, UNKNOWN, MISSING, DUPLICATE, MAGNITUDE)


class JointInputError(ValueError):
    """A joint-named message that cannot be used.

    Attributes:
        reason: one of `REASONS` (short, fixed: a good counter / throttling key).
        field: the message field that was being read ("effort", "position", ...).
    The ``str()`` is ``"<field>: <reason> (<detail>)"``.
    """

    def __init__(self, reason: str, field: str, detail: str = "") -> None:
        self.reason = reason
        self.field = field
        self.detail = detail
        super().__init__(f"{field}: {reason}" + (f" ({detail})" if detail else ""))


class JointOrder:
    """The joint order a node works in, and the conversion of named vectors into it.

    Args:
        expected: joint names in the node's order (e.g. the ``joints`` parameter), unique, non-empty.
        ignore_extra: names that are not expected are skipped instead of refused as "unknown joint name", as
            ROS consumers take the joints they need by name (issue 13: ros2_control's joint_state_broadcaster
            publishes the OM-X's gripper joints beside the arm's). Every expected joint must still be there once;
            duplicates, NaN/inf and length mismatches stay errors; the extras' values are not checked.
            ``extra`` holds the names skipped by the last call (``()`` when none).
    Raises:
        ConfigError: if ``expected`` is empty or has duplicates.
    """

    __slots__ = ("names", "n", "ignore_extra", "extra", "_list", "_tuple", "_index", "_last_names", "_last_perm",
                 "_last_extra")

    def __init__(self, expected: Sequence[str], *, ignore_extra: bool = False) -> None:
        names = tuple(str(s) for s in expected)
        if not names:
            raise ConfigError("joint list is empty: expected at least one joint name")
        if len(set(names)) != len(names):
            raise ConfigError(f"joint list {list(names)} has duplicates: expected unique names")
        self.names: tuple[str, ...] = names
        self.n: int = len(names)
        self._list = list(names)
        self._tuple = names
        self._index = {name: i for i, name in enumerate(names)}
        self.ignore_extra = bool(ignore_extra)
        self.extra: tuple[str, ...] = ()
        self._last_names: Optional[list] = None
        self._last_perm: Optional[np.ndarray] = None
        self._last_extra: tuple[str, ...] = ()

    # ------------------------------------------------------------------ public
    def order(self, names: Sequence[str], values: ArrayLike, *, field: str = "effort",
              limit: Limit = None) -> np.ndarray:
        """Values of ``names`` re-ordered to this order, as a new (n,) float64 array.

        Args:
            names: joint names of the message (``msg.name``), any order, each expected joint once.
            values: one value per name (``msg.effort`` etc.), in the field's unit (A, N·m, rad, rad/s).
            field: field name, only used in error messages.
            limit: optional absolute bound in the same unit: scalar, or (n,) in *this* order;
                any |value| > limit is rejected as "absurd magnitude".
        Raises:
            JointInputError: empty message, len(names) != len(values), NaN/inf, unknown, missing
                or duplicate name, |value| > limit.
        """
        n_names = len(names)
        if n_names == 0 and len(values) == 0:
            raise JointInputError(EMPTY, field)
        if n_names != len(values):
            raise JointInputError(LENGTH, field, f"{n_names} names, {len(values)} values")
        perm = self._permutation(names, field)
        raw = np.array(values, dtype=float)
        out = raw if perm is None else raw[perm]
        if self.extra:   # the extras' values are not ours to judge: check the selected ones
            values = out
        if isinstance(limit, float):
            # a scalar bound is checked on the message's own floats (~0.3 µs for 4, a numpy check ~1.5 µs);
            # one comparison covers both checks: NaN fails <=, and inf exceeds any finite bound
            ok = all(-limit <= v <= limit for v in values)
        elif limit is None:
            ok = np.isfinite(out).all()
        else:
            ok = (np.abs(out) <= limit).all()
        if not ok:
            self._reject_values(out, limit, field)
        return out

    def order_optional(self, names: Sequence[str], values: ArrayLike, *, field: str = "effort",
                       limit: Limit = None) -> Optional[np.ndarray]:
        """Like `order`, but an empty field (JointState leaves unused fields empty) gives None.

        ``names`` must still be valid and complete when the field is present; an empty field with
        non-empty names is "not provided", not an error. Empty names *and* empty values raise EMPTY.
        """
        if len(values) == 0:
            if len(names) == 0:
                raise JointInputError(EMPTY, field)
            self._permutation(names, field)   # names must still be right
            return None
        return self.order(names, values, field=field, limit=limit)

    # ----------------------------------------------------------------- private
    def _reject_values(self, out: np.ndarray, limit: Limit, field: str) -> None:
        """Raise the JointInputError for the first non-finite or over-limit value of ``out``."""
        finite = np.isfinite(out)
        if not finite.all():
            bad = self.names[int(np.flatnonzero(~finite)[0])]
            raise JointInputError(NON_FINITE, field, f"joint {bad}")
        bound = np.broadcast_to(np.asarray(limit, dtype=float), out.shape)
        i = int(np.flatnonzero(np.abs(out) > bound)[0])
        raise JointInputError(MAGNITUDE, field,
                              f"joint {self.names[i]} = {out[i]:g}, |limit| {float(bound[i]):g}")

    def _permutation(self, names: Sequence[str], field: str) -> Optional[np.ndarray]:
        """None when ``names`` is already in order, else an index array: out = values[perm]. Sets ``extra``."""
        if names == self._list or names == self._tuple:
            self.extra = ()
            return None
        if self._last_names is not None and names == self._last_names:
            self.extra = self._last_extra
            return self._last_perm
        self.extra = ()
        n_names = len(names)
        if len(set(names)) != n_names:
            seen: set = set()
            dup = next(s for s in names if s in seen or seen.add(s))
            raise JointInputError(DUPLICATE, field, f"joint {dup}")
        index = self._index
        extra = tuple(s for s in names if s not in index)
        if extra and not self.ignore_extra:
            raise JointInputError(UNKNOWN, field, f"{extra[0]!r} not in {list(self.names)}")
        if n_names - len(extra) != self.n:
            present = set(names)
            missing = [s for s in self.names if s not in present]
            raise JointInputError(MISSING, field, f"joint {missing[0]}")
        position = {s: i for i, s in enumerate(names)}
        perm = np.array([position[s] for s in self.names], dtype=np.intp)
        self._last_names = list(names)
        self._last_perm = perm
        self._last_extra = self.extra = extra
        return perm


_ORDERS: dict[tuple, JointOrder] = {}


def order_joint_values(names: Sequence[str], values: ArrayLike, expected: Sequence[str], *,
                       field: str = "effort", limit: Limit = None) -> np.ndarray:
    """``values`` (one per ``names``) re-ordered to ``expected``, as an (n,) float64 array.

    One-shot form of `JointOrder.order` (a `JointOrder` per distinct ``expected`` is cached).
    ``limit``: absolute bound, scalar or (n,) in ``expected`` order, same unit as the values.
    Raises `JointInputError` (see `REASONS`) or ConfigError for a bad ``expected``.
    """
    key = tuple(expected)
    order = _ORDERS.get(key)
    if order is None:
        order = _ORDERS[key] = JointOrder(key)
    return order.order(names, values, field=field, limit=limit)


def order_optional_values(names: Sequence[str], values: ArrayLike, expected: Sequence[str], *,
                          field: str = "effort", limit: Limit = None) -> Optional[np.ndarray]:
    """As `order_joint_values`, but an empty ``values`` field (with valid names) returns None."""
    key = tuple(expected)
    order = _ORDERS.get(key)
    if order is None:
        order = _ORDERS[key] = JointOrder(key)
    return order.order_optional(names, values, field=field, limit=limit)
