"""Wait until a server's process has discovered this node's clients, so a first reply is not lost.

A ready service or action client (``service_is_ready``, ``server_is_ready``) has discovered the
server; the server may not yet have discovered the client's reply reader, and a reply sent
before it has is dropped: under load in CI a goal was executed and its response never came.
DDS discovery delivers a participant's readers, and its writers, each in the order they were
made, so once the server's node answers a probe client made after the real clients, its process
knows them all. The probe is the node's own ``list_parameters`` service (every rclpy node has
it; it changes nothing), retried until answered.
"""

from __future__ import annotations

import time
from typing import Callable

__all__ = ["running_stack", "seen_by", "server_of", "servers_of"]


def servers_of(node, service: str) -> list[str]:
    """The fully qualified names of the nodes that offer ``service`` (a fully qualified service name;
    for an action, its ``<name>/_action/send_goal``) in ``node``'s graph: the server need not be called
    what the stack calls it (a remapped planner, a stand-in), and a killed server's node stays in the
    graph until its lease runs out, beside the one that replaced it."""
    out = []
    for name, namespace in node.get_node_names_and_namespaces():
        offered = node.get_service_names_and_types_by_node(name, namespace)
        if any(s == service for s, _ in offered):
            out.append(f"{namespace.rstrip('/')}/{name}")
    return out


def server_of(node, service: str) -> str | None:
    """The first of :func:`servers_of`, or None."""
    found = servers_of(node, service)
    return found[0] if found else None


def seen_by(node, server: str, timeout: float, wait_done: Callable[[object, float], None],
            attempt: float = 2.0) -> bool:
    """Whether node ``server`` (fully qualified) answered a probe from ``node`` within ``timeout`` s.

    ``wait_done(future, seconds)`` returns when the future is done or the seconds are over (it
    spins the node, or sleeps while another thread does); each probe waits ``attempt`` s.
    """
    from rcl_interfaces.srv import ListParameters

    probe = node.create_client(ListParameters, f"{server}/list_parameters")
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() <= deadline:
            if not probe.service_is_ready():
                wait_done(None, min(0.05, max(0.0, deadline - time.monotonic())))
                continue
            future = probe.call_async(ListParameters.Request(depth=1))
            wait_done(future, min(attempt, max(0.0, deadline - time.monotonic())))
            if future.done():
                return True
            probe.remove_pending_request(future)
        return False
    finally:
        node.destroy_client(probe)


STACK_NODES = ("valve_driver", "planner", "model")


def running_stack(namespace: str = "/jam", seconds: float = 2.0, answer_within: float = 1.5) -> list[str]:
    """The stack's nodes already running in ``namespace`` in this process's ROS domain: seen by a probe
    node over ``seconds`` of discovery, and answering a probe (``seen_by``) within ``answer_within`` s. A
    killed process's node stays in the graph until its lease runs out; only one that answers is running.
    A tool that starts a stack of its own checks this first, so that two stacks never share one board."""
    from .processes import Client

    def wait_done(future, wait):
        end = time.monotonic() + wait
        while (future is None or not future.done()) and time.monotonic() < end:
            time.sleep(0.01)

    probe = Client("stack_probe", namespace=namespace)
    try:
        deadline = time.monotonic() + seconds
        while True:
            found = sorted(f"{ns.rstrip('/')}/{name}" for name, ns in probe.node.get_node_names_and_namespaces()
                           if ns == namespace and name in STACK_NODES)
            if found or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        return [name for name in found if seen_by(probe.node, name, answer_within, wait_done, attempt=0.5)]
    finally:
        probe.close()
