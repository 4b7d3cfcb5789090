"""The recorder behind `boom-slope record`: raw (serialized) subscriptions of every topic, or the
named ones, written to rosbag2 with rosbags (MCAP by default, sqlite3 on request), flushed every
`flush_period` so that a killed recorder still leaves a bag that reads up to its last flush.

The callbacks only stamp and queue: a `BackgroundWriter` thread writes, flushes and rewrites
metadata.yaml (every `metadata_period`), so the executor never waits on the disk and messages are
taken off the middleware as they come, on a busy machine too.

Like `ros2 bag record`, each topic is subscribed with QoS adapted to its publishers (best effort if
any publisher is; transient local only if all are) and the offered profiles are kept in the bag.
"""
from __future__ import annotations

import importlib
from functools import partial
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from boom_slope.analysis.bag_writer import BackgroundWriter
from boom_slope.msgdefs import typestore

ALWAYS = ("/parameter_events", "/diagnostics")
PRIORITY_BOOST = 10  # nice steps above the process's own: the recorder before the nodes it records
QUEUE_DEPTH = 1000   # per topic on the recorder's side: seconds of backlog at the graph's rates


def raise_priority(steps: int = PRIORITY_BOOST) -> str:
    """Lower this process's nice value by `steps` if allowed; says what it got."""
    import os

    before = os.nice(0)
    try:
        os.nice(-steps)
    except (PermissionError, OSError) as exc:
        return f"priority unchanged (nice {before}): {exc}"
    return f"priority raised: nice {before} -> {os.nice(0)}"


def message_class(msgtype: str):
    """'sensor_msgs/msg/Range' -> the rclpy message class."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _rosbags_qos(profile):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(duration) -> QosTime:
        ns = duration.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)), depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=t(profile.deadline), lifespan=t(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=False,
    )


class RecorderNode(Node):
    def __init__(self, output: str | Path, topics: list[str] | None = None, storage: str = "mcap",
                 flush_period: float = 0.5, use_sim_time: bool = False, metadata_period: float = 5.0):
        super().__init__("boom_slope_recorder", namespace="/", enable_rosout=False,
                         start_parameter_services=False)
        if use_sim_time:
            from rclpy.parameter import Parameter

            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.priority = raise_priority()
        self.wanted = None if topics is None else set(topics) | set(ALWAYS)
        self.writer = BackgroundWriter(output, typestore(), storage, flush_period, metadata_period)
        self._recorded: dict[str, object] = {}
        self.unknown_types: set[str] = set()
        # Wall-clock timer: under use_sim_time a simulator holding its clock (waiting to start)
        # must not stop discovery (the writer flushes on its own thread, on the wall clock).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.2, self._discover, clock=steady)
        self._discover()
        self.get_logger().info(f"recording to {output} ({storage}); {self.priority}")

    def _qos_for(self, topic: str) -> tuple[QoSProfile, list]:
        infos = self.get_publishers_info_by_topic(topic)
        profiles = [i.qos_profile for i in infos]
        best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles)
        latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        return qos, [_rosbags_qos(p) for p in profiles]

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or (self.wanted is not None and topic not in self.wanted):
                continue
            if not self.get_publishers_info_by_topic(topic):
                continue  # only a subscriber so far: its type may not be the publisher's
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                if msgtype not in self.unknown_types:
                    self.unknown_types.add(msgtype)
                    self.get_logger().warning(f"not recording {topic}: message type {msgtype} unknown here")
                continue
            qos, offered = self._qos_for(topic)
            self.writer.add_topic(topic, msgtype, offered)
            self._recorded[topic] = self.create_subscription(
                cls, topic, partial(self._on_message, topic), qos, raw=True)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.get_clock().now().nanoseconds, data)

    def missing_topics(self) -> list[str]:
        """Named topics that no publisher has offered yet."""
        return sorted(set(self.wanted or ()) - set(self._recorded) - set(ALWAYS))

    def stop_safely(self) -> None:
        self.writer.close()
