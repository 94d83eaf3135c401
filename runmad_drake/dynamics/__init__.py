"""The runMaD model's force elements (muscles, contact, passive and arm torques) and its
implicit dynamics f(x, ẋ, u) = 0 with the exact sparse Jacobian
(:class:`~runmad_drake.dynamics.residual.RunmadDynamics`)."""

from runmad_drake.dynamics.residual import RunmadDynamics

__all__ = ["RunmadDynamics"]
