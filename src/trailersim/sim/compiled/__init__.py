"""The compiled engine: the plant, the actuator, the measurement and the torque layers as one
compiled segment between two calls of a controller (:class:`CompiledStepper`); numba loads
only when this package is imported."""

from trailersim.sim.compiled.stepper import CompiledStepper, compiled_plants

__all__ = ["CompiledStepper", "compiled_plants"]
