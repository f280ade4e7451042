"""The error of the assembly planner (a user error: the CLI prints it as one ``waldo: ...`` line)."""
from waldo.assist.errors import UserError


class AssemblyError(UserError):
    """A rig map, configuration or prop model the planner cannot build instructions for."""
