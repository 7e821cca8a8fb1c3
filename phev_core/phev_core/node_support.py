"""Helpers shared by the project's ROS 2 nodes: parameters declared from one table
(name, default, description, range, read-only) that also writes the node's --help.

Imported by node modules only; rcl_interfaces is imported lazily so that phev_core
itself stays free of ROS graph dependencies.
"""

import time


def declare_parameters(node, table):
    """Declare a node's parameters from its table (name, default, description, limits,
    read-only). A double parameter given an integer (``-p max_duration_s:=30``, as users
    type it) takes it as that double; the type stays double for every later set."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.parameter import Parameter

    overrides = getattr(node, '_parameter_overrides', {})     # rclpy keeps them there (no public getter)
    for name, default, description, limits, read_only in table:
        descriptor = ParameterDescriptor(description=description, read_only=read_only)
        if limits is not None:
            if isinstance(default, int) and not isinstance(default, bool):
                descriptor.integer_range = [IntegerRange(from_value=limits[0], to_value=limits[1], step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(limits[0]), to_value=float(limits[1]), step=0.0)]
        override = overrides.get(name)
        if isinstance(default, float) and override is not None and override.type_ == Parameter.Type.INTEGER:
            node.declare_parameter(name, float(override.value), descriptor, ignore_override=True)
        else:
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
    faster than with the SingleThreadedExecutor), else the SingleThreadedExecutor.

    Spin it with ``spin_slices``, never with ``spin()``: with this rclpy (the Jazzy PyPI
    wheel) the EventsExecutor's ``spin()`` and an unbounded ``spin_until_future_complete``
    busy-loop at 100 % CPU without dispatching a single callback and ignore SIGINT
    (reproduced with a bare subscriber; the same calls with a finite timeout work), so
    the project always spins it in bounded slices."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


SPIN_SLICE_S = 0.2


class StopSignals:
    """SIGINT and SIGTERM as a request to stop, checked between spin slices.

    rclpy's own handlers are not used (nodes call rclpy.init with SignalHandlerOptions.NO):
    with this rclpy they shut down only the default context, and for SIGTERM they then
    chain to the default action, which kills the process before any bag is closed. Here a
    signal sets ``received`` and completes the futures the spin loop waits on (a busy
    EventsExecutor does not return at the end of a slice while callbacks keep coming,
    but it does when its future completes); the callback in progress finishes, and the
    node closes what it has open."""

    def __init__(self):
        self.received = None
        self.futures = []
        self._previous = {}

    def __enter__(self):
        import signal

        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._on_signal)
        return self

    def _on_signal(self, signum, frame):
        self.received = signum
        for future in self.futures:
            if not future.done():
                future.set_result(None)

    def __exit__(self, *exc):
        import signal

        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


class ArrivalGaps:
    """The longest wait between two arrivals of a stream (a node's 100 Hz states), on the
    monotonic clock, and the label (a step) of the arrival that ended it: what a node
    reports at its end, so that a stall of the machine or of the node shows in its log."""

    def __init__(self):
        self.count = 0
        self.last = None
        self.longest_s = 0.0
        self.longest_label = None

    def arrived(self, label=None):
        now = time.monotonic()
        if self.last is not None and now - self.last > self.longest_s:
            self.longest_s, self.longest_label = now - self.last, label
        self.last = now
        self.count += 1


def spin_slices(executor, context=None, until=None, done=None, stop=None):
    """Spin ``executor`` in slices of SPIN_SLICE_S until the context shuts down, ``until()``
    is true, the future ``done`` completes or ``stop`` (StopSignals) got a signal (see
    ``make_executor`` for why in slices)."""
    import rclpy
    from rclpy.task import Future

    done = done if done is not None else Future()
    if stop is not None:
        stop.futures.append(done)
    while (rclpy.ok(context=context) and not done.done() and not (until is not None and until())
           and not (stop is not None and stop.received)):
        executor.spin_until_future_complete(done, timeout_sec=SPIN_SLICE_S)


def ros_argument_problem(error):
    """One line for an rcl argument error (its text carries C source locations)."""
    text = str(error).split(', at /')[0]
    return text.replace('failed to initialize rcl: ', 'bad ROS arguments: ')


def parameter_problem(error):
    """One line naming the parameter and value for rclpy's parameter exceptions."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    if isinstance(error, InvalidParameterValueException):
        text = str(error)
        reason = text.split('Reason: ', 1)[-1].rsplit(':', 1)[0]
        return f"parameter: {reason}"
    if isinstance(error, InvalidParameterTypeException):
        return f"parameter: {str(error).rsplit(':', 1)[0]}"
    if isinstance(error, OSError):
        return f"{error.filename or 'file'}: {error.strerror or error}"
    return str(error)


def run_node(executable, docstring, table, node_class, args=None, finished=None):
    """main() of a node: --help from the parameter table, a one-line error for bad input
    (exit 2), spin until SIGINT/SIGTERM or until ``finished(node)``, clean shutdown
    (StopSignals: the spin returns, the node's ``close()`` runs; no traceback). A node
    whose ``failure()`` names a reason at the end fails the run with it in one line (exit 1)."""
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from phev_core.errors import InputError

    if help_requested(sys.argv if args is None else args):
        print_node_help(executable, docstring, table)
        return 0
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions

    with StopSignals() as stop:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as error:        # rcl rejects the arguments: a bad --ros-args or params file
            print(f"{executable}: error: {ros_argument_problem(error)}", file=sys.stderr)
            return 2
        try:
            node = node_class()
        except (InputError, ParameterException, OSError) as error:
            print(f"{executable}: error: {parameter_problem(error)}", file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        executor = make_executor()
        executor.add_node(node)
        try:
            spin_slices(executor, until=None if finished is None else lambda: finished(node),
                        done=getattr(node, 'finished', None), stop=stop)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            # a node that ran to its end but whose result cannot stand says why (exit 1)
            failure = node.failure() if hasattr(node, 'failure') and (finished is None or finished(node)) else None
            if failure:
                print(f"{executable}: error: {failure}", file=sys.stderr, flush=True)
            if hasattr(node, 'close'):
                node.close()
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    code = 1 if failure else 0
    if args is None:                     # the executable itself (argv): everything is closed, leave now
        exit_now(code)
    return code


def exit_now(code):
    """End the process with ``code`` once a node has shut down cleanly (its bag closed, its
    node destroyed, rclpy shut down): the standard streams flushed, then without the
    interpreter's teardown of numba's, cvxpy's and rclpy's modules, which took 0.3 s of the
    time to stop on an idle machine and 2-3 s on a loaded one (README: within a second)."""
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
