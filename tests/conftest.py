"""Shared fixtures: reference rollouts are computed once per session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def rollouts():
    """Reference rollouts (quadprog) of the built-in scenarios, computed on demand."""
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import load_scenario

    cache: dict[str, object] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = rollout(load_scenario(name))
        return cache[name]

    return get
