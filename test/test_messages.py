"""Every boom_slope_msgs message and the service round-trip through rclpy's serialization and through
a rosbags typestore registered from the `.msg`/`.srv` files in msg_defs/: the same bytes both ways."""
from __future__ import annotations

import importlib

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from boom_slope.msgdefs import interface_texts, typestore

TYPENAMES = sorted(interface_texts())


def rclpy_class(typename: str):
    pkg, kind, name = typename.split("/")
    if kind == "srv":
        base, part = name.rsplit("_", 1)
        return getattr(getattr(importlib.import_module(f"{pkg}.srv"), base), part)
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def fill(msg, seed: list[int]) -> None:
    """Give every field a distinct non-default value, recursing into nested messages."""
    for field, ftype in msg.get_fields_and_field_types().items():
        seed[0] += 1
        k = seed[0]
        value = getattr(msg, field)
        if ftype in ("double", "float"):
            setattr(msg, field, 0.25 * k - 1.0)
        elif ftype == "boolean":
            setattr(msg, field, k % 2 == 1)
        elif ftype in ("uint8", "octet"):
            setattr(msg, field, k % 256)
        elif ftype in ("uint32", "int32", "uint64", "int64", "uint16", "int16"):
            setattr(msg, field, 1000 * k)
        elif ftype == "string":
            setattr(msg, field, f"value-{k}-é")
        elif ftype == "sequence<uint8>":
            setattr(msg, field, bytes(range(k % 7, k % 7 + 11)))
        elif ftype == "sequence<double>":
            setattr(msg, field, [0.5 * k + i for i in range(k % 3 + 2)])
        elif ftype == "sequence<boolean>":
            setattr(msg, field, [(k + i) % 2 == 1 for i in range(k % 3 + 3)])
        elif ftype == "sequence<string>":
            setattr(msg, field, [f"s{k}-{'x' * i}" for i in range(k % 3 + 2)])
        elif hasattr(value, "get_fields_and_field_types"):
            fill(value, seed)
        else:
            raise AssertionError(f"test does not know how to fill {field}: {ftype}")


def to_rosbags(msg, typename: str, store):
    """The same content as a rosbags message object, built field by field from its definition."""
    cls = store.types[typename]
    fields = {}
    for name, _ftype in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            nested = type(value)
            pkg = nested.__module__.split(".")[0]
            fields[name] = to_rosbags(value, f"{pkg}/msg/{nested.__name__}", store)
        elif _ftype.startswith("sequence<uint8"):
            fields[name] = np.frombuffer(bytes(value), dtype=np.uint8)
        elif _ftype == "sequence<double>":
            fields[name] = np.array(value, dtype=np.float64)
        elif _ftype == "sequence<boolean>":
            fields[name] = np.array(value, dtype=bool)
        elif _ftype == "sequence<string>":
            fields[name] = list(value)
        else:
            fields[name] = value
    return cls(**fields)


_PRIMITIVE_SIZE = {"bool": 1, "byte": 1, "char": 1, "uint8": 1, "int8": 1, "uint16": 2, "int16": 2,
                   "uint32": 4, "int32": 4, "float32": 4, "uint64": 8, "int64": 8, "float64": 8}


def cdr_padding(store, typename: str, msg) -> set[int]:
    """Byte offsets that XCDR1 alignment leaves as padding, walked independently from the field
    definitions (the encapsulation header's 4 bytes come first; alignment counts after them)."""
    pad: set[int] = set()
    pos = 0

    def align(n: int) -> None:
        nonlocal pos
        while pos % n:
            pad.add(pos + 4)
            pos += 1

    def walk(tname: str, value) -> None:
        nonlocal pos
        for name, (kind, detail) in store.fielddefs[tname][1]:
            field = getattr(value, name)
            if kind.name == "NAME":
                walk(detail, field)
            elif kind.name == "BASE" and detail[0] == "string":
                align(4)
                pos += 4 + len(field.encode()) + 1
            elif kind.name == "BASE":
                size = _PRIMITIVE_SIZE[detail[0]]
                align(size)
                pos += size
            elif kind.name == "SEQUENCE" and detail[0][1][0] == "string":
                align(4)
                pos += 4
                for item in field:
                    align(4)
                    pos += 4 + len(item.encode()) + 1
            elif kind.name == "SEQUENCE":
                align(4)
                pos += 4
                size = _PRIMITIVE_SIZE[detail[0][1][0]]
                if len(field):
                    align(size)
                pos += size * len(field)
            else:
                raise AssertionError(f"walker does not know {tname}.{name}: {kind} {detail}")

    walk(typename, msg)
    pad.update(range(pos + 4, (pos + 3) // 4 * 4 + 4))  # Fast-CDR rounds the end up to 4 bytes
    return pad


def assert_same_but_padding(a: bytes, b: bytes, padding: set[int]) -> None:
    end = min(len(a), len(b))
    assert set(range(end, max(len(a), len(b)))) <= padding, f"lengths {len(a)} != {len(b)}"
    differing = {i for i in range(end) if a[i] != b[i]}
    assert differing <= padding, f"bytes differ outside padding at {sorted(differing - padding)}"


@pytest.mark.parametrize("typename", TYPENAMES)
def test_same_bytes_through_rclpy_and_rosbags(typename):
    store = typestore()
    cls = rclpy_class(typename)
    msg = cls()
    fill(msg, [0])
    rclpy_bytes = bytes(serialize_message(msg))
    bag_msg = to_rosbags(msg, typename, store)
    rosbags_bytes = bytes(store.serialize_cdr(bag_msg, typename))
    # Equal everywhere but in alignment padding, whose content CDR leaves unspecified
    # (Fast-CDR does not clear it; rosbags writes zeros).
    padding = cdr_padding(store, typename, bag_msg)
    assert_same_but_padding(rclpy_bytes, rosbags_bytes, padding)
    assert all(rosbags_bytes[i] == 0 for i in padding if i < len(rosbags_bytes))
    # and back: each side reads the other's bytes to the same content
    assert deserialize_message(rosbags_bytes, cls) == msg
    again = store.deserialize_cdr(rclpy_bytes, typename)
    assert bytes(store.serialize_cdr(again, typename)) == rosbags_bytes


def test_every_interface_is_covered():
    names = set(TYPENAMES)
    for msg in ("ActuatorCommand", "BoomRoll", "ByteFrame", "ControllerStatus", "SuspensionState"):
        assert f"boom_slope_msgs/msg/{msg}" in names
    assert {"boom_slope_msgs/srv/SetMode_Request", "boom_slope_msgs/srv/SetMode_Response"} <= names


def test_constants_agree_between_message_and_service():
    from boom_slope_msgs.msg import ControllerStatus
    from boom_slope_msgs.srv import SetMode

    for mode in ("OFF", "AUTO", "MANUAL", "HOLD"):
        assert getattr(ControllerStatus, f"MODE_{mode}") == getattr(SetMode.Request, f"MODE_{mode}")


def test_every_field_documents_its_unit_or_meaning():
    """Each field line of our definitions carries a comment (units live there)."""
    for typename, text in interface_texts().items():
        for line in text.splitlines():
            code = line.split("#", 1)[0].strip()
            if code and "=" not in code:
                assert "#" in line, f"{typename}: field '{code}' has no comment"
