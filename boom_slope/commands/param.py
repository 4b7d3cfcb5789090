"""Read and change the parameters of a running node (what `ros2 param` does on ROS installs):

  boom-slope param get  NODE NAME        print the value
  boom-slope param set  NODE NAME VALUE  set it (VALUE is read as YAML: 7, 0.5, true, [1, 2], text)
  boom-slope param list NODE             names with their descriptions
  boom-slope param dump NODE             every parameter, as a ROS parameter file

NODE is a node name (`slope_controller`, taken in the /boom namespace) or a fully-qualified one
(`/boom/slope_controller`). A value the node refuses is reported with the node's reason, exit 1."""
from __future__ import annotations

import argparse
import sys
import time

from boom_slope.commands import CommandError
from boom_slope.topics import DEFAULT_NAMESPACE

NAME = "param"
HELP = "get, set, list or dump the parameters of a running node"
ORDER = 80


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["get", "set", "list", "dump"])
    parser.add_argument("node", help="node name, e.g. slope_controller or /boom/slope_controller")
    parser.add_argument("name", nargs="?", help="parameter name (get, set)")
    parser.add_argument("value", nargs="?", help="new value, as YAML (set)")
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="seconds to wait for the node (default 5)")


def fully_qualified(node: str) -> str:
    return node if node.startswith("/") else f"{DEFAULT_NAMESPACE}/{node}"


def parse_value(text: str):
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return text if value is None else value


def _graph_nodes(node, executor, patience: float) -> list[str]:
    """The other nodes this client has discovered; on a loaded machine discovery can still be under
    way when the wait for the services ends, so an empty graph is given `patience` more seconds."""
    deadline = time.monotonic() + patience
    while True:
        names = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()
                       if n != "boom_slope_param_client")
        if names or time.monotonic() >= deadline:
            return names
        executor.spin_once(timeout_sec=0.1)


def run(args: argparse.Namespace) -> int:
    if args.action in ("get", "set") and not args.name:
        raise CommandError(f"'param {args.action}' needs a parameter NAME")
    if args.action == "set" and args.value is None:
        raise CommandError("'param set' needs a VALUE")

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    target = fully_qualified(args.node)
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node("boom_slope_param_client", context=context, start_parameter_services=False,
                             enable_rosout=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = AsyncParameterClient(node, target)
        if not client.wait_for_services(timeout_sec=args.timeout):
            names = _graph_nodes(node, executor, min(2.0, args.timeout))
            raise CommandError(f"node {target} not found (no parameter services within {args.timeout:g} s); "
                               f"nodes in the graph: {', '.join(names) or 'none'}")

        def call(future):
            executor.spin_until_future_complete(future, timeout_sec=args.timeout)
            if not future.done():
                raise CommandError(f"node {target} did not answer within {args.timeout:g} s")
            return future.result()

        declared = call(client.list_parameters([], 0)).result.names
        if args.action in ("get", "set") and args.name not in declared:
            raise CommandError(f"node {target} has no parameter '{args.name}'; it has: {', '.join(sorted(declared))}")

        if args.action == "get":
            (value,) = call(client.get_parameters([args.name])).values
            print(parameter_value_to_python(value))
            return 0
        if args.action == "set":
            value = parse_value(args.value)
            (result,) = call(client.set_parameters([Parameter(args.name, value=value)])).results
            if not result.successful:
                print(f"refused: {result.reason}", file=sys.stderr)
                return 1
            print(f"set {target} {args.name} = {value!r}")
            return 0
        if args.action == "list":
            descriptors = call(client.describe_parameters(sorted(declared))).descriptors
            for d in descriptors:
                print(f"{d.name}: {d.description}" if d.description else d.name)
            return 0
        # dump: a ROS parameter file that --params-file takes back
        import yaml

        values = call(client.get_parameters(sorted(declared))).values
        flat = {name: parameter_value_to_python(v) for name, v in zip(sorted(declared), values)}
        from boom_slope.config import unflatten

        print(yaml.safe_dump({target: {"ros__parameters": unflatten(flat)}}, sort_keys=True), end="")
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
