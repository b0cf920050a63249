# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fixed message layouts: the bytes that never change between messages of a topic.

Encoding is plain CDR, little endian, with the 4-byte encapsulation header
``00 01 00 00`` that rmw_fastrtps writes (XCDR1, CDR_LE). Alignment is relative
to the end of the encapsulation header. Padding bytes are written as zeros;
Fast-CDR leaves them uninitialised, which is the only difference from
``serialize_message`` (readers ignore padding).

:class:`MultiArrayLayout` is the ``layout`` of a ``std_msgs`` multi-array
(encoded once, every message of a topic starts with it). :class:`FixedLayout`
covers messages with fixed strings and sequence lengths (:func:`joint_state_layout`,
:func:`battery_state_layout`, :func:`odometry_layout`): a whole series at once for the
offline bags, or one message at a time for the plant node's speed-loop topics. No ROS
import is needed here.
"""

import functools
import struct
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, SupportsFloat

import numpy as np
import numpy.typing as npt

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, options 0

_HDR = len(ENCAPSULATION)


def _pad(offset, align):
    """Number of padding bytes to bring ``offset`` (relative to the CDR body) to ``align``."""
    return (-offset) % align


class MultiArrayLayout:
    """A fixed ``std_msgs/MultiArrayLayout``: dims of ``(label, size, stride)`` and data_offset.

    The serialized layout never changes between messages of a topic, so it is
    encoded once here; :meth:`prefix` returns everything from the encapsulation
    header up to the first data element (including the data length field).
    """

    def __init__(self, dims: Iterable[tuple[str, int, int]] = (), data_offset: int = 0) -> None:
        self.dims = tuple((str(label), int(size), int(stride)) for label, size, stride in dims)
        self.data_offset = int(data_offset)
        body = bytearray()
        body += len(self.dims).to_bytes(4, "little")
        for label, size, stride in self.dims:
            raw = label.encode("utf-8") + b"\x00"
            body += b"\x00" * _pad(len(body), 4)
            body += len(raw).to_bytes(4, "little") + raw
            body += b"\x00" * _pad(len(body), 4)
            body += size.to_bytes(4, "little") + stride.to_bytes(4, "little")
        body += b"\x00" * _pad(len(body), 4)
        body += self.data_offset.to_bytes(4, "little")
        self._body = bytes(body)

    @classmethod
    def labelled(cls, labels: Iterable[str]) -> "MultiArrayLayout":
        """Layout with one dim per value: ``dim[i].label`` names ``data[i]`` (size 1, stride 1)."""
        return cls(dims=[(label, 1, 1) for label in labels])

    @functools.lru_cache(maxsize=64)  # noqa: B019 - few layouts, all module-level constants
    def prefix(self, count: int, element_align: int) -> bytes:
        """Bytes before the data elements: header, layout, data length and alignment padding.

        :param count: number of data elements in every message.
        :param element_align: alignment of one element in bytes (8 for float64, 1 for uint8).
        """
        body = self._body + int(count).to_bytes(4, "little")
        # Fast-CDR aligns the element array even when it is empty.
        body += b"\x00" * _pad(len(body), element_align)
        return ENCAPSULATION + body


EMPTY_LAYOUT = MultiArrayLayout()


_ALIGN = {"i4": 4, "u4": 4, "f4": 4, "f8": 8, "u1": 1}
_FORMAT = {"i4": "<i", "u4": "<I", "f4": "<f", "f8": "<d", "u1": "<B"}


class FixedLayout:
    """CDR body of a message whose strings and sequence lengths never change.

    Built once field by field (with CDR alignment relative to the end of the
    encapsulation header). :meth:`encode` stamps the per-message values into
    copies of the template for a whole series at once; :meth:`encode_one`
    makes one message (the plant node's speed-loop topics). Padding is zero.
    """

    def __init__(self) -> None:
        self._body = bytearray()
        self.slots: dict[str, tuple[int, np.dtype]] = {}  # name -> (offset incl. header, dtype)
        self._one: tuple[bytes, list[tuple[struct.Struct, int]]] | None = None

    def _align(self, n):
        self._body += b"\x00" * ((-len(self._body)) % n)

    def value(self, kind: str, default: float = 0, name: str | None = None) -> None:
        """Append one primitive (``kind``: i4 u4 f4 f8 u1); a ``name`` makes it a
        per-message slot, else ``default`` is the same in every message."""
        self._align(_ALIGN[kind])
        if name is not None:
            self.slots[name] = (_HDR + len(self._body), np.dtype("<" + kind))
        self._body += struct.pack(_FORMAT[kind], default)

    def string(self, text: str) -> None:
        raw = text.encode("utf-8") + b"\x00"
        self.value("u4", len(raw))
        self._body += raw

    def sequence(self, kind: str, names: Sequence[str]) -> None:
        """A sequence of ``len(names)`` primitives, each a named slot."""
        self.value("u4", len(names))
        # Fast-CDR aligns the element array even when it is empty.
        self._align(_ALIGN[kind])
        for name in names:
            self.value(kind, 0, name)

    def string_sequence(self, texts: Sequence[str]) -> None:
        self.value("u4", len(texts))
        for text in texts:
            self.string(text)

    def array(self, kind: str, count: int, default: float = 0) -> None:
        """A fixed-size array (``kind[count]`` in the .msg: no length field) of one
        ``default`` value in every message, e.g. a covariance."""
        for _ in range(count):
            self.value(kind, default)

    @property
    def template(self) -> bytes:
        return ENCAPSULATION + bytes(self._body)

    def encode(self, n: int, values: Mapping[str, npt.ArrayLike]) -> npt.NDArray[np.uint8]:
        """``(n, size)`` uint8 rows; ``values`` maps slot name to an ``(n,)`` array."""
        template = np.frombuffer(self.template, dtype=np.uint8)
        out = np.empty((n, template.size), dtype=np.uint8)
        out[:] = template
        for name, column in values.items():
            offset, dtype = self.slots[name]
            col = np.ascontiguousarray(np.asarray(column, dtype=dtype).reshape(n))
            out[:, offset:offset + dtype.itemsize] = col.view(np.uint8).reshape(n, dtype.itemsize)
        return out

    def encode_one(self, *values: SupportsFloat) -> bytes:
        """One serialized message: ``values`` fill every slot, in the order the slots were
        added."""
        if self._one is None:
            self._one = (self.template, [(struct.Struct("<" + dtype.char), offset)
                                         for offset, dtype in self.slots.values()])
        template, slots = self._one
        if len(values) != len(slots):
            raise ValueError(f"expected {len(slots)} slot values ({', '.join(self.slots)}), "
                             f"got {len(values)}")
        buf = bytearray(template)
        for (st, offset), value in zip(slots, values, strict=False):
            st.pack_into(buf, offset, value)
        return bytes(buf)


def header_fields(layout: FixedLayout, frame_id: str = "") -> None:
    """A ``std_msgs/Header``: slots ``stamp.sec`` and ``stamp.nanosec``, a fixed frame id."""
    layout.value("i4", 0, "stamp.sec")
    layout.value("u4", 0, "stamp.nanosec")
    layout.string(frame_id)


@functools.lru_cache(maxsize=16)
def _joint_state_layout(names, with_position):
    layout = FixedLayout()
    header_fields(layout)
    layout.string_sequence(list(names))
    for field in ("position", "velocity", "effort"):
        kept = with_position or field != "position"
        slots = [f"{field}[{i}]" for i in range(len(names))] if kept else []
        layout.sequence("f8", slots)
    return layout


def joint_state_layout(names: Iterable[str], with_position: bool = True) -> FixedLayout:
    """``sensor_msgs/msg/JointState`` with the fixed joint ``names``: slots ``stamp.*``,
    ``position[i]`` (unless ``with_position`` is false: an empty array), ``velocity[i]``,
    ``effort[i]``."""
    return _joint_state_layout(tuple(names), bool(with_position))


# sensor_msgs/msg/BatteryState power_supply_status values (the message's constants)
STATUS_UNKNOWN, STATUS_CHARGING, STATUS_DISCHARGING, STATUS_NOT_CHARGING = 0, 1, 2, 3


def battery_current(dc_current: float | np.floating[Any] | npt.NDArray[np.floating[Any]]
                    ) -> np.float32 | npt.NDArray[np.float32]:
    """``BatteryState.current`` [A] (float32) of the DC-link current drawn ``dc_current`` [A]
    (positive while the motor draws power): its negative, as the message counts a discharging
    battery negative. Adding +0.0 after the rounding makes no current (or one below float32's
    range) +0.0, never -0.0. Scalar (a numpy float32) or array: the one rounding used by the
    graph and the offline bags.
    """
    zero = np.float32(0.0)
    if np.ndim(dc_current) == 0:
        return np.float32(-float(dc_current)) + zero
    return (-np.asarray(dc_current, dtype=np.float64)).astype(np.float32) + zero


def power_supply_status(current: float | np.floating[Any] | npt.NDArray[np.floating[Any]]
                        ) -> int | npt.NDArray[np.uint8]:
    """``power_supply_status`` of the float32 ``BatteryState.current`` ``current`` [A]:
    DISCHARGING below zero, CHARGING above, NOT_CHARGING at exactly zero, UNKNOWN for NaN.

    The threshold is exactly zero of the published value, so the status never contradicts
    the sign a reader sees in ``current``; the simulated bus has no noise to filter (the mean
    DC current is exactly zero only while no switch conducts and no diode does). Scalar (an
    int) or array (uint8).
    """
    if np.ndim(current) == 0:
        c = float(current)
        return (STATUS_DISCHARGING if c < 0.0 else STATUS_CHARGING if c > 0.0
                else STATUS_NOT_CHARGING if c == 0.0 else STATUS_UNKNOWN)
    arr = np.asarray(current, dtype=np.float32)
    out = np.full(arr.shape, STATUS_UNKNOWN, dtype=np.uint8)
    out[arr < 0] = STATUS_DISCHARGING
    out[arr > 0] = STATUS_CHARGING
    out[arr == 0] = STATUS_NOT_CHARGING
    return out


@functools.lru_cache(maxsize=16)
def battery_state_layout(frame_id: str = "", present: bool = True) -> FixedLayout:
    """``sensor_msgs/msg/BatteryState`` of a DC bus: slots ``stamp.*``, ``voltage``,
    ``current`` (:func:`battery_current`) and ``power_supply_status``
    (:func:`power_supply_status`); ``header.frame_id`` is ``frame_id``.

    Temperature, charge, capacities and percentage are not modelled: NaN, as the message
    definition asks for unmeasured values. Health and technology are UNKNOWN (0): the bus
    is an ideal voltage source, with no chemistry and nothing to judge its health by. Cell
    arrays (no cells), location and serial number are empty.
    """
    layout = FixedLayout()
    header_fields(layout, frame_id)
    nan = float("nan")
    layout.value("f4", 0.0, "voltage")
    layout.value("f4", nan)           # temperature
    layout.value("f4", 0.0, "current")
    for _ in range(4):                # charge, capacity, design_capacity, percentage
        layout.value("f4", nan)
    layout.value("u1", STATUS_UNKNOWN, "power_supply_status")
    layout.value("u1", 0)             # power_supply_health: UNKNOWN
    layout.value("u1", 0)             # power_supply_technology: UNKNOWN
    layout.value("u1", 1 if present else 0)
    layout.sequence("f4", [])         # cell_voltage
    layout.sequence("f4", [])         # cell_temperature
    layout.string("")                 # location
    layout.string("")                 # serial_number
    return layout


@functools.lru_cache(maxsize=16)
def odometry_layout(frame_id: str, child_frame_id: str) -> FixedLayout:
    """``nav_msgs/msg/Odometry`` of a vehicle on a straight road: slots ``stamp.*``,
    ``position.x`` [m] and ``linear.x`` [m/s]; every other value is fixed.

    ``header.frame_id`` = ``frame_id`` (the odometry frame), ``child_frame_id`` (the body
    frame, in which the twist is given). Position y, z = 0, orientation the identity
    quaternion (0, 0, 0, 1), angular velocity 0, both covariances all zeros.
    """
    layout = FixedLayout()
    header_fields(layout, frame_id)
    layout.string(child_frame_id)
    layout.value("f8", 0.0, "position.x")
    layout.value("f8", 0.0)           # position.y
    layout.value("f8", 0.0)           # position.z
    for q in (0.0, 0.0, 0.0, 1.0):    # orientation x, y, z, w
        layout.value("f8", q)
    layout.array("f8", 36)            # pose covariance
    layout.value("f8", 0.0, "linear.x")
    for _ in range(5):                # linear.y, linear.z, angular.x, .y, .z
        layout.value("f8", 0.0)
    layout.array("f8", 36)            # twist covariance
    return layout
