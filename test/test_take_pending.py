"""nodes.runtime.take_pending: the slope controller's tick takes the estimates that arrived before it
(on the simulated clock) through rclpy's Subscription.handle.take_message, the call rclpy's own
executor and wait_for_message make; rclpy has no public API for it. This fails loudly if rclpy
changes that call, instead of the lockstepped graph silently answering a tick late."""
from __future__ import annotations

import time


def test_take_pending_hands_over_what_no_executor_has_taken():
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from boom_slope.nodes.runtime import take_pending

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("take_pending_probe", context=context)  # in no executor: nothing spins it
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        by_executor: list[str] = []
        sub = node.create_subscription(String, "take_pending_check", lambda m: by_executor.append(m.data), qos)
        pub = node.create_publisher(String, "take_pending_check", qos)
        taken: list[str] = []
        assert take_pending(sub, lambda m: taken.append(m.data)) == 0  # nothing yet: no message, no error
        deadline = time.monotonic() + 30.0  # discovery on a loaded machine
        k = 0
        while not taken and time.monotonic() < deadline:
            pub.publish(String(data=f"message {k}"))
            k += 1
            time.sleep(0.05)
            take_pending(sub, lambda m: taken.append(m.data))
        assert taken, "take_pending never handed a published message over (rclpy's take call changed?)"
        assert all(isinstance(m, str) and m.startswith("message ") for m in taken)
        numbers = [int(m.split()[1]) for m in taken]
        assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)  # in order, each once
        assert by_executor == []  # taken by hand, the callback given, not the subscription's own
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_rclpy_call_take_pending_relies_on_exists():
    """The names themselves, so that an rclpy upgrade names what moved."""
    from rclpy.subscription import Subscription

    assert isinstance(getattr(Subscription, "handle", None), property), "rclpy Subscription.handle is gone"
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    assert hasattr(_rclpy.Subscription, "take_message"), "rclpy's Subscription handle has no take_message"
