"""`boom-slope sim`'s probe (boom_slope.nodes.graph_probe) against real rclpy nodes: the scenario
starts only once the recorder reads every topic the run is judged on, including those that only the
recorder reads (the simulator's truth). Without that a bag can miss the first seconds of the run, and
the transient it is judged on (stop 15's CI: 0.019 rad RMS for 0.027)."""
from __future__ import annotations

import rclpy
from std_msgs.msg import String

from boom_slope.nodes.graph_probe import GraphProbe

ESTIMATE, TRUTH = "/boom/roll/estimate", "/boom/sim/state"


class NoneDead:
    """The launcher's process set, with every process alive."""

    @staticmethod
    def dead() -> list:
        return []


def test_the_probe_waits_for_the_recorder_on_a_topic_only_it_reads():
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    probe = GraphProbe()
    try:
        sim = rclpy.create_node("suspension_sim", namespace="/boom", context=context)
        sim.create_publisher(String, ESTIMATE, 10)
        sim.create_publisher(String, TRUTH, 10)
        controller = rclpy.create_node("slope_controller", namespace="/boom", context=context)
        controller.create_subscription(String, ESTIMATE, lambda _: None, 10)
        recorder = rclpy.create_node("boom_slope_recorder", context=context)
        recorder.create_subscription(String, ESTIMATE, lambda _: None, 10)
        nodes = ["/boom/suspension_sim", "/boom/slope_controller"]

        # the recorder reads the estimate but not yet the truth: not connected, and the reason says so
        failure = probe.wait_connected(nodes, [ESTIMATE], NoneDead(), timeout=3.0, recorded=(TRUTH,))
        assert failure is not None and f"topic {TRUTH} (1 publishers, not recorded yet)" in failure, failure
        assert ESTIMATE not in failure, failure
        # without asking for the truth the same graph is connected (what the probe checked before)
        assert probe.wait_connected(nodes, [ESTIMATE], NoneDead(), timeout=30.0) is None

        recorder.create_subscription(String, TRUTH, lambda _: None, 10)
        assert probe.wait_connected(nodes, [ESTIMATE], NoneDead(), timeout=30.0, recorded=(TRUTH,)) is None
        for node in (sim, controller, recorder):
            node.destroy_node()
    finally:
        probe.close()
        rclpy.shutdown(context=context)
