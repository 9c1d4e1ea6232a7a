"""The motion controllers: the paper's sliding-mode controller ``sm`` and the PID baseline ``pid``."""

from swarmbus.contract.hookspecs import hookimpl


@hookimpl
def register_plugins(register) -> None:  # noqa: ANN001
    from swarmbus_plugins.controllers.nodes import PIDController, SMController

    register(SMController)
    register(PIDController)
