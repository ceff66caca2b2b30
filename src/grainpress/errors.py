"""Exceptions that a user can cause.

Every error a user can provoke (bad scenario value, impossible geometry, unstable time
step, missing file) is raised as a :class:`GrainpressError` subclass whose message names
the field and what is allowed.  The command line prints the message alone (no
traceback) and exits with status 2; from Python the exception propagates as usual.
"""


class GrainpressError(Exception):
    """Base class of the errors a user can cause; the message is shown as it is."""


class ScenarioError(GrainpressError):
    """A scenario file or object is malformed, out of range or physically impossible."""


class SimulationError(GrainpressError):
    """A simulation cannot go on: blow-up, inverted element, divergence.

    The message names the step, the entity (particle, element, contact) and the likely
    cause, so that the user knows which setting to change.
    """


class RunDirectoryError(GrainpressError):
    """A run directory is missing, incomplete or not a grainpress run."""
