"""Helpers shared by the project's ROS 2 nodes: parameters declared from one table
(name, default, description, range, read-only) that also writes the node's --help.

Imported by node modules only; rcl_interfaces is imported lazily so that phev_core
itself stays free of ROS graph dependencies.
"""


def declare_parameters(node, table):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    for name, default, description, limits, read_only in table:
        descriptor = ParameterDescriptor(description=description, read_only=read_only)
        if limits is not None:
            if isinstance(default, int) and not isinstance(default, bool):
                descriptor.integer_range = [IntegerRange(from_value=limits[0], to_value=limits[1], step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(limits[0]), to_value=float(limits[1]), step=0.0)]
        node.declare_parameter(name, default, descriptor)


def help_requested(argv):
    """-h/--help among the arguments before any --ros-args."""
    arguments = list(argv[1:])
    if '--ros-args' in arguments:
        arguments = arguments[:arguments.index('--ros-args')]
    return '-h' in arguments or '--help' in arguments


def print_node_help(executable, docstring, table):
    print(f"usage: {executable} [--ros-args -p NAME:=VALUE ... | --params-file FILE]\n")
    print(docstring.strip() + '\n')
    print('parameters:')
    for name, default, description, limits, read_only in table:
        extra = [] if limits is None else [f"range {limits[0]:g}..{limits[1]:g}"]
        if read_only:
            extra.append('read-only')
        suffix = f" ({', '.join(extra)})" if extra else ''
        print(f"  {name} (default {default!r}){suffix}\n      {description}")


def make_executor(context=None):
    """EventsExecutor where this rclpy has it (a publish/reply round trip is several times
    faster than with the SingleThreadedExecutor), else the SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def run_node(executable, docstring, table, node_class, args=None, finished=None):
    """main() of a node: --help from the parameter table, a one-line error for bad input
    (exit 2), spin until Ctrl-C or until ``finished(node)``, clean shutdown."""
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from phev_core.errors import InputError

    if help_requested(sys.argv if args is None else args):
        print_node_help(executable, docstring, table)
        return 0
    rclpy.init(args=args)
    try:
        node = node_class()
    except InputError as error:
        print(f"{executable}: error: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    try:
        if finished is None:
            executor.spin()
        else:
            while rclpy.ok() and not finished(node):
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        node.get_logger().info('interrupted')
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
