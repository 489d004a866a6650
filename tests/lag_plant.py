"""A first-order lag y(k+1) = -a y(k) + b u(k) as a per-sample model stepper, the plant the
learning-control tests (ILC, repetitive control, the learning stage) run under ``ModelRig``."""

from __future__ import annotations

from workbench.ident.arx import ARXModel


class LagStepper:
    """First-order lag y(k+1) = -a y(k) + b u(k) as a per-sample model."""

    def __init__(self, a: float, b: float) -> None:
        self.a, self.b = float(a), float(b)
        self.reset()

    @classmethod
    def of(cls, model: ARXModel) -> LagStepper:
        """The lag of a first-order ARX model (``a[0]``, ``b[0]``)."""
        return cls(model.a[0], model.b[0])

    def reset(self) -> None:
        self.y = 0.0

    def step(self, u: float) -> float:
        self.y = -self.a * self.y + self.b * u
        return self.y
