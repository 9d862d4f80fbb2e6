"""The schema of the config's ``importer.ros`` mapping: which message field of which topic
holds each state (read by :mod:`mbi_cli.io.importers.ros_bag`)."""

from __future__ import annotations

import math
import re
from typing import Any

from mbi_cli.errors import InputError

__all__ = ["check_ros_mapping", "parse_field_path"]

_ROS_KEYS = ("topics", "stamp", "gap_s", "typestore")
_TOPIC_KEYS = ("topic", "fields")
_STAMPS = ("auto", "header", "log")
_TOKEN = re.compile(r"(?P<attr>[A-Za-z][A-Za-z0-9_]*)|\[(?P<index>[^\[\]]*)\]|(?P<dot>\.)")
_MAX_TOPICS = 64
_MAX_FIELDS = 256


def parse_field_path(text: Any) -> tuple[tuple[str, Any], ...]:
    """Parse a message field path such as ``position[0]``, ``pose.position.x`` or
    ``position[elbow]``.

    Returns
    -------
    tuple of (kind, value)
        ``("attr", name)`` a field; ``("index", i)`` item ``i`` of a sequence (negative from
        the end); ``("name", text)`` the item whose position the text has in the sibling
        field ``name`` (as in sensor_msgs/JointState: ``position[elbow]``).

    Raises
    ------
    InputError
        Not a path of that form (fields start with a letter; no ``_`` first: no internals).
    """
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"expected a field path such as 'position[0]', got {text!r}")
    steps: list[tuple[str, Any]] = []
    pos, prev = 0, "dot"  # a path starts like after a dot: with a field name
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        kind = m.lastgroup if m else None
        ok = (kind == "attr" and prev == "dot") or (kind in ("index", "dot") and prev != "dot")
        if m is None or not ok or (kind == "index" and prev == "index_name"):
            raise InputError(
                f"{text!r} is not a field path at character {pos + 1}; expected fields joined "
                "by '.', each optionally indexed: position[0], pose.position.x, position[elbow]"
            )
        if kind == "attr":
            steps.append(("attr", m.group("attr")))
        elif kind == "index":
            raw = m.group("index").strip().strip("'\"")
            if re.fullmatch(r"-?\d{1,9}", raw):
                steps.append(("index", int(raw)))
            elif raw and steps[-1][0] == "attr":
                steps.append(("name", raw))
                kind = "index_name"
            else:
                raise InputError(
                    f"{text!r}: index [{m.group('index')}] is not an integer or a name (a name "
                    "indexes a field right after it: position[elbow])"
                )
        prev = kind
        pos = m.end()
    if prev == "dot":
        raise InputError(f"{text!r} ends with '.'; expected a field name after it")
    return tuple(steps)


def check_ros_mapping(value: Any) -> dict[str, Any]:
    """Validate the config's ``importer.ros`` mapping; return a plain copy of it.

    The mapping::

        topics:                     # one entry per topic; each state from exactly one field
          - topic: /joint_states
            fields: {alpha: "position[0]", alpha_dot: "velocity[0]"}
        stamp: auto                 # header stamp when every message has one, else log time;
                                    # header | log to force one
        gap_s: 0.3                  # a longer pause in a topic ends a demo (default 10 Ts)
        typestore: latest           # message types for ROS 2 bags without definitions

    Whether the states are exactly ``system.state_names`` is checked when importing.

    Raises
    ------
    InputError
        The message tail for the config's error (``expected ..., got ...``).
    """
    if not isinstance(value, dict):
        raise InputError(f"expected a mapping with keys {', '.join(_ROS_KEYS)}, got {value!r}")
    for key in value:
        if key not in _ROS_KEYS:
            raise InputError(f"unknown key {key!r} (expected one of: {', '.join(_ROS_KEYS)})")
    out: dict[str, Any] = {}
    topics = value.get("topics")
    if not isinstance(topics, list) or not 1 <= len(topics) <= _MAX_TOPICS:
        raise InputError(
            f"topics: expected a list of 1 to {_MAX_TOPICS} mappings {{topic: NAME, fields: "
            f"{{STATE: FIELD_PATH, ...}}}}, got "
            + (f"{len(topics)} items" if isinstance(topics, list) else type(topics).__name__)
        )
    seen: dict[str, int] = {}
    out["topics"] = []
    for i, item in enumerate(topics):
        where = f"topics: item {i}"
        if not isinstance(item, dict):
            raise InputError(f"{where}: expected a mapping with keys topic, fields")
        for key in item:
            if key not in _TOPIC_KEYS:
                raise InputError(f"{where}: unknown key {key!r} (expected one of: topic, fields)")
        topic, fields = item.get("topic"), item.get("fields")
        if not isinstance(topic, str) or not topic.strip():
            raise InputError(f"{where}: topic: expected a topic name such as /joint_states")
        if not isinstance(fields, dict) or not 1 <= len(fields) <= _MAX_FIELDS:
            raise InputError(
                f"{where}: fields: expected a mapping of state names to field paths, e.g. "
                "{alpha: 'position[0]'}"
            )
        for state, path in fields.items():
            if not isinstance(state, str):
                raise InputError(f"{where}: fields: expected state names as keys, got {state!r}")
            if state in seen:
                raise InputError(
                    f"{where}: fields: {state!r} is already mapped in item {seen[state]}; "
                    "expected each state from one field"
                )
            seen[state] = i
            try:
                parse_field_path(path)
            except InputError as exc:
                raise InputError(f"{where}: fields: {state}: {exc}") from None
        out["topics"].append({"topic": topic, "fields": dict(fields)})
    if "stamp" in value:
        if value["stamp"] not in _STAMPS:
            raise InputError(f"stamp: expected one of {', '.join(_STAMPS)}, got {value['stamp']!r}")
        out["stamp"] = value["stamp"]
    if "gap_s" in value:
        gap = value["gap_s"]
        if gap is not None and (
            isinstance(gap, bool)
            or not isinstance(gap, int | float)
            or not 0 < gap <= 1e6
            or not math.isfinite(gap)
        ):
            raise InputError(f"gap_s: expected a number in (0, 1e6] s or null, got {gap!r}")
        out["gap_s"] = None if gap is None else float(gap)
    if "typestore" in value:
        store = value["typestore"]
        if not isinstance(store, str) or not re.fullmatch(r"[a-z0-9_]{1,40}", store):
            raise InputError(
                f"typestore: expected a rosbags store name such as latest or ros2_humble, "
                f"got {store!r}"
            )
        out["typestore"] = store
    return out
