"""What the package's launch files share (``launch/*.launch.py``): how a node's exit ends
the launch. ``launch`` is imported only when a launch calls it, so the launch files (and
the tests that load them without launch) import this module freely.
"""
from __future__ import annotations


class NodeFailed(RuntimeError):
    """A launched node exited with an error status: raised in the launch so that launch
    shuts everything down with this reason and ``ros2 launch`` exits 1 (a ``Shutdown``
    action alone stops the launch with exit status 0)."""


def stop_launch(event, context):
    """``on_exit`` of every node: the launch stops when any node exits (these nodes run
    until stopped, so an exit is a failure -- a refused configuration exits 2 -- or a stop
    the rest of the system must follow), naming the node and its exit status. A clean exit
    (status 0: the node was stopped) is a ``Shutdown``; an error status raises
    :class:`NodeFailed` in the launch, which makes ``ros2 launch`` shut the rest down and
    exit 1, so a script or CI job starting the launch sees the failure. Once the launch is
    shutting down, an exit is the shutdown's own doing (a node stopped while it was still
    importing exits with the signal's status) and changes nothing."""
    from launch.actions import OpaqueFunction, Shutdown  # the launch's own import
    if context.is_shutdown:
        return None          # the launch is stopping already, by its own signals to the nodes
    reason = f"{event.process_name} exited with status {event.returncode}; stopping the launch"
    if not event.returncode:
        return Shutdown(reason=reason)

    def fail(_context):
        raise NodeFailed(reason)
    return OpaqueFunction(function=fail)
