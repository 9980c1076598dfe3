"""Reliability scenarios: fuzz every interface, restarts, floods, two hosts.

``fuzz`` makes malformed inputs (pure, seeded); ``stack`` runs the nodes and measures; ``netns``
builds and removes the two-host namespaces. Used by tests/integration/test_reliability_*.py (small
counts under ``make test``, full counts under ``make soak``) and by tools/reliability.py, which
writes docs/reliability.md.
"""
