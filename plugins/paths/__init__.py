"""Preset paths: the ``fixed_path`` planner that publishes a circle, a square or given points."""

from swarmbus.contract.hookspecs import hookimpl


@hookimpl
def register_plugins(register) -> None:  # noqa: ANN001
    from swarmbus_plugins.paths.fixed import FixedPath

    register(FixedPath)
