"""The one error a control domain raises when its simulator is not installed (kitchen's
gymnasium-robotics, dmc's dm-control): `python -m eval control` turns it into one line and exit 2."""


class EnvUnavailable(RuntimeError):
    """The simulator this evaluation needs is not installed."""
