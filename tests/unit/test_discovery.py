"""jam_controller.discovery.seen_by's loop, with a stand-in node: it retries an unanswered probe,
gives up at its deadline, and always removes its probe client."""

from __future__ import annotations


class _Future:
    def __init__(self, answered: bool):
        self._done = answered

    def done(self) -> bool:
        return self._done


class _Probe:
    def __init__(self, ready_after: int, answer_on: int | None):
        self.ready_after, self.answer_on = ready_after, answer_on
        self.checks = self.calls = 0
        self.removed = []

    def service_is_ready(self) -> bool:
        self.checks += 1
        return self.checks > self.ready_after

    def call_async(self, request):
        self.calls += 1
        return _Future(self.answer_on is not None and self.calls >= self.answer_on)

    def remove_pending_request(self, future):
        self.removed.append(future)


class _Node:
    def __init__(self, probe):
        self.probe, self.made, self.destroyed = probe, [], []

    def create_client(self, srv_type, name):
        self.made.append((srv_type.__name__, name))
        return self.probe

    def destroy_client(self, client):
        self.destroyed.append(client)


def _no_wait(future, seconds):
    assert seconds >= 0.0


def test_an_unanswered_probe_is_dropped_and_sent_again_until_answered():
    from jam_controller.discovery import seen_by

    probe = _Probe(ready_after=2, answer_on=3)
    node = _Node(probe)
    assert seen_by(node, "/jam/planner", 5.0, _no_wait)
    assert node.made == [("ListParameters", "/jam/planner/list_parameters")]
    assert probe.calls == 3 and len(probe.removed) == 2       # two lost replies, then one answered
    assert node.destroyed == [probe]


def test_a_server_that_never_answers_gives_false_at_the_deadline_and_the_probe_is_destroyed():
    import time

    from jam_controller.discovery import seen_by

    probe = _Probe(ready_after=0, answer_on=None)
    node = _Node(probe)
    waited = []
    start = time.monotonic()
    assert not seen_by(node, "/jam/planner", 0.2, lambda f, s: (waited.append(s), time.sleep(s)), attempt=0.05)
    assert 0.2 <= time.monotonic() - start < 2.0
    assert probe.calls >= 2 and len(probe.removed) == probe.calls
    assert max(waited) <= 0.05 and node.destroyed == [probe]


def test_a_service_that_never_appears_gives_false_without_calling():
    from jam_controller.discovery import seen_by

    probe = _Probe(ready_after=10**9, answer_on=1)
    node = _Node(probe)
    assert not seen_by(node, "/jam/planner", 0.1, lambda f, s: __import__("time").sleep(s))
    assert probe.calls == 0 and node.destroyed == [probe]


class _Graph:
    def get_node_names_and_namespaces(self):
        return [("model", "/jam"), ("planner_b", "/jam"), ("echo", "/")]

    def get_service_names_and_types_by_node(self, name, namespace):
        offered = {"planner_b": ["/jam/solve", "/jam/reach_target/_action/send_goal"], "echo": ["/solve"]}
        return [(s, ["t"]) for s in offered.get(name, [])]


def test_the_server_is_found_by_what_it_offers_whatever_its_name():
    from jam_controller.discovery import server_of

    graph = _Graph()
    assert server_of(graph, "/jam/solve") == "/jam/planner_b"
    assert server_of(graph, "/jam/reach_target/_action/send_goal") == "/jam/planner_b"
    assert server_of(graph, "/solve") == "/echo"          # the root namespace gives no double slash
    assert server_of(graph, "/jam/stop") is None
