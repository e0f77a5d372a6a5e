"""Set-up of the whole suite: hypothesis profiles.

Hypothesis profiles: ``dev`` (few examples, the default) and ``ci`` (more examples, the same
ones every run, chosen when ``CI=true``); ``HYPOTHESIS_PROFILE=NAME`` picks one explicitly.
A test's own ``@settings(max_examples=...)`` still wins over the profile.
"""

import os

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """Register and load the hypothesis profiles (not when the hypothesis plugin is disabled:
    the SocketCAN stage runs with ``-p no:hypothesispytest`` to start faster)."""
    if not config.pluginmanager.has_plugin("hypothesispytest"):
        return
    from hypothesis import HealthCheck, settings

    # Both derive from hypothesis' defaults, not from whatever profile it picked on its own
    # (it loads its built-in "ci" profile whenever CI is set, to any value). deadline=None:
    # the suite runs in parallel (xdist) on shared machines, where a per-example deadline
    # measures the neighbours' load, not the code.
    default = settings.get_profile("default")
    settings.register_profile("dev", default, max_examples=25, deadline=None)
    settings.register_profile(
        "ci",
        default,
        max_examples=200,
        derandomize=True,
        print_blob=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    ci = os.environ.get("CI", "").lower() == "true"
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if ci else "dev"))
