"""The small protocols that carry the architecture.

Owns the typing contracts every plant, controller and command reference obeys,
so the simulation loop can drive any of them.  It must hold no behaviour:
implementations live in :mod:`flightmfsmc.plants` and
:mod:`flightmfsmc.controllers`.

A plant is clocked at the plant step ``dt``.  ``reset(seed)`` recreates all of
its state and returns the outputs at ``t = 0``; ``step(d)`` holds the input
vector ``d`` (one float per name in ``input_names``) over one step and returns
the outputs at the end of it (one float per name in ``output_names``).
Derivative outputs (``pdot_radps2``) are evaluated with the input that was
held over the step just taken.  A plant may also offer ``provenance()``, a
JSON-able dict of what it was built from (model, files, trim point), which
the runner stores in the run's ``meta.json``.

A controller is clocked at its own step.  ``update(y, r)`` takes the
measurement vector ``y`` (plant outputs followed by applied actuator
positions, named by ``measurement_names`` given at construction) and the
references ``r`` (one ``(y_d, ydot_d, yddot_d)`` triple per channel) and
returns the command vector ``u`` (one float per channel).  ``diagnostics()``
returns the floats named by ``diagnostic_names`` for the step just computed.
Both must return a new list at every call: the simulation loop keeps them in
its log without copying.
"""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable


__all__ = ["Plant", "Controller"]


@runtime_checkable
class Plant(Protocol):
    dt: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def reset(self, seed: int | None = None) -> list[float]: ...

    def step(self, d: Sequence[float]) -> list[float]: ...

    def input_gain(self, output: str, input: str, t: float) -> float:
        """True partial derivative of ``output`` with respect to ``input`` at time ``t``."""
        ...


@runtime_checkable
class Controller(Protocol):
    dt: float
    channel_names: tuple[str, ...]
    diagnostic_names: tuple[str, ...]

    def reset(self, seed: int | None = None) -> None: ...

    def update(self, y: Sequence[float], r: Sequence[tuple[float, float, float]]) -> list[float]: ...

    def diagnostics(self) -> list[float]: ...
