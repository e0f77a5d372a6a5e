"""Keep Rerun's usage analytics off in everything exohil runs.

Rerun 0.41 has no ``RERUN_ANALYTICS=0`` switch. Its native analytics pipeline (the SDK, the
``rerun`` CLI, the native and ``--serve-web`` viewers) stays off when any of these holds,
checked in this order when the pipeline starts (``re_analytics``, ``native/pipeline.rs``):

1. ``analytics_enabled: false`` in the user's ``~/.config/rerun/analytics.json``
   (``rerun analytics disable``);
2. the environment variable ``CI`` is set, to any value — unless ``FORCE_RERUN_ANALYTICS``
   is set, which turns analytics on whatever the rest says.

So :func:`disable_rerun_analytics` sets ``CI`` and removes ``FORCE_RERUN_ANALYTICS`` from this
process's environment before ``rerun`` is loaded; every viewer exohil spawns inherits it
(checked: ``rerun`` 0.41 logs "Analytics disabled on CI" at debug level). The *web* viewer runs
in a browser and reads neither; it posts analytics whatever its URL says, so exohil serves its
page with a Content-Security-Policy that allows connections to this machine only
(:mod:`exohil.telemetry.viewer`).
"""

import os
from collections.abc import MutableMapping

#: Any value disables Rerun's analytics; this one says who set it.
CI_VALUE = "exohil-no-rerun-analytics"


def disable_rerun_analytics(environ: MutableMapping[str, str] | None = None) -> None:
    """Make Rerun (this process and the viewers it spawns) record no usage analytics.

    Args:
        environ: The environment to change (default: this process's ``os.environ``).
    """
    env = os.environ if environ is None else environ
    env.pop("FORCE_RERUN_ANALYTICS", None)
    env.setdefault("CI", CI_VALUE)


def analytics_environment(base: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default: ``os.environ``) for a child ``rerun`` process, analytics off."""
    env = dict(os.environ if base is None else base)
    disable_rerun_analytics(env)
    return env
