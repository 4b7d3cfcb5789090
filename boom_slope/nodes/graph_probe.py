"""The ROS side of `boom-slope sim`: an rclpy node in the launcher's process that waits until the
graph is connected, starts the simulation and follows its progress, while watching the processes."""
from __future__ import annotations

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from boom_slope.nodes.runtime import SENSOR_QOS, stamp_to_seconds

CALL_ATTEMPTS = 3  # a service request asked again when its reply does not come (see GraphProbe._call)


class GraphProbe:
    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node("boom_slope_launcher", context=self.context, enable_rosout=False,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = -1.0

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    @staticmethod
    def _dead(procs) -> str | None:
        dead = procs.dead()
        if not dead:
            return None
        p = dead[0]
        return (f"{p.launch.fqn if p.launch.executable != 'boom-slope' else 'the recorder'} died with exit code "
                f"{p.exit_code()}; the end of its log ({p.log}):\n{p.log_tail()}")

    def wait_connected(self, node_fqns: list[str], topics: list[str], procs, timeout: float,
                       recorded: tuple[str, ...] = ()) -> str | None:
        """None once every node is in the graph, every one of `topics` has a publisher and a
        subscriber, and the recorder has subscribed to these and to each of `recorded` (topics that
        only the recorder reads, such as the simulator's truth); else the reason."""
        deadline = time.monotonic() + timeout
        missing: list[str] = []
        while time.monotonic() < deadline:
            dead = self._dead(procs)
            if dead:
                return dead
            names = {f"{ns.rstrip('/')}/{n}" for n, ns in self.node.get_node_names_and_namespaces()}
            missing = [f"node {n}" for n in node_fqns if n not in names]
            if "/boom_slope_recorder" not in names:
                missing.append("the recorder")
            for topic in (*topics, *recorded):
                pubs = self.node.get_publishers_info_by_topic(topic)
                all_subs = self.node.get_subscriptions_info_by_topic(topic)
                subs = [s for s in all_subs if s.node_name != "boom_slope_recorder"]
                is_recorded = len(subs) < len(all_subs)
                if not pubs or (topic in topics and not subs) or not is_recorded:
                    counts = f"{len(pubs)} publishers" + (f", {len(subs)} subscribers" if topic in topics else "")
                    missing.append(f"topic {topic} ({counts}{'' if is_recorded else ', not recorded yet'})")
            if not missing:
                # let the publishers' side see the matches too: a bag that misses the first seconds
                # of the run misses the transient the run is judged on
                self.spin_for(0.5)
                return None
            self.spin_for(0.2)
        return f"the graph did not connect within {timeout:g} s; still missing: " + "; ".join(missing)

    def _call(self, client, request, timeout: float):
        """The done future of `request`, asked up to CALL_ATTEMPTS times (`timeout` s each), or None.
        A server can write its reply before it has matched this client's reader, and Fast DDS then
        drops it (ros2/rmw_fastrtps#842, on a loaded machine); every request asked here (a mode, a
        start, a parameter) is idempotent, so asking again is safe."""
        for _ in range(CALL_ATTEMPTS):
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            if future.done():
                return future
            client.remove_pending_request(future)
        return None

    def start_simulation(self, sim_fqn: str, procs, timeout: float = 10.0) -> str | None:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, f"{sim_fqn}/start")
        deadline = time.monotonic() + timeout
        while not client.wait_for_service(timeout_sec=0.2):
            if self._dead(procs):
                return self._dead(procs)
            if time.monotonic() > deadline:
                return f"service {sim_fqn}/start did not appear within {timeout:g} s"
        future = self._call(client, Trigger.Request(), timeout)
        if future is None:
            return f"{sim_fqn}/start did not answer within {timeout:g} s, asked {CALL_ATTEMPTS} times"
        if not future.result().success:
            return f"the simulator refused to start: {future.result().message}"
        return None

    def set_bool_parameter(self, node_fqn: str, name: str, value: bool, timeout: float = 10.0) -> str | None:
        """Set a bool parameter of a node; None when it was accepted, else what went wrong."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        client = self.node.create_client(SetParameters, f"{node_fqn}/set_parameters")
        if not client.wait_for_service(timeout_sec=timeout):
            return f"service {node_fqn}/set_parameters did not appear within {timeout:g} s"
        param = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value))
        future = self._call(client, SetParameters.Request(parameters=[param]), timeout)
        if future is None:
            return f"{node_fqn}/set_parameters did not answer within {timeout:g} s, asked {CALL_ATTEMPTS} times"
        result = future.result().results[0]
        return None if result.successful else f"{node_fqn} refused {name}={value}: {result.reason}"

    def set_mode(self, service: str, mode: str, procs, timeout: float = 10.0) -> str | None:
        from boom_slope_msgs.srv import SetMode

        client = self.node.create_client(SetMode, service)
        deadline = time.monotonic() + timeout
        while not client.wait_for_service(timeout_sec=0.2):
            if self._dead(procs):
                return self._dead(procs)
            if time.monotonic() > deadline:
                return f"service {service} did not appear within {timeout:g} s"
        future = self._call(client, SetMode.Request(mode=getattr(SetMode.Request, f"MODE_{mode}")), timeout)
        if future is None:
            return f"{service} did not answer within {timeout:g} s, asked {CALL_ATTEMPTS} times"
        if not future.result().success:
            return f"the controller refused {mode}: {future.result().message}"
        return None

    def spin_sim_for(self, state_topic: str, seconds: float, wall_timeout: float, end: float = float("inf")) -> float:
        """Spin until the simulation has advanced `seconds` of its own time (or reached `end`), at most
        `wall_timeout` wall seconds; returns the simulated seconds it advanced."""
        from boom_slope_msgs.msg import SuspensionState

        def on_state(msg):
            self.sim_time = max(self.sim_time, stamp_to_seconds(msg.header.stamp))

        sub = self.node.create_subscription(SuspensionState, state_topic, on_state, SENSOR_QOS)
        start, deadline = self.sim_time, time.monotonic() + wall_timeout
        try:
            while self.sim_time < min(start + seconds, end - 0.5e-2) and time.monotonic() < deadline:
                self.spin_for(0.1)
        finally:
            self.node.destroy_subscription(sub)
        return self.sim_time - start

    def wait_sim_time(self, state_topic: str, until: float, procs, timeout: float) -> str | None:
        from boom_slope_msgs.msg import SuspensionState

        def on_state(msg):
            self.sim_time = max(self.sim_time, stamp_to_seconds(msg.header.stamp))

        sub = self.node.create_subscription(SuspensionState, state_topic, on_state, SENSOR_QOS)
        deadline = time.monotonic() + timeout
        last_progress, last_time = time.monotonic(), self.sim_time
        try:
            while self.sim_time < until - 0.5e-2:  # the simulator's final state is stamped at its end
                dead = self._dead(procs)
                if dead:
                    return dead
                now = time.monotonic()
                if self.sim_time > last_time:
                    last_progress, last_time = now, self.sim_time
                elif now - last_progress > 10.0:
                    return (f"the simulation stopped advancing at t = {self.sim_time:.2f} s "
                            f"(no {state_topic} for 10 s)")
                if now > deadline:
                    return f"the scenario did not finish within {timeout:g} s of wall time"
                self.spin_for(0.1)
        finally:
            self.node.destroy_subscription(sub)
        return None
