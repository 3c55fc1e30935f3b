"""The project's exceptions: every user-facing failure is one of these, with a message that says what
went wrong, where, and what to do about it. The CLIs turn them into exit codes."""


class MissionPlannerError(Exception):
    """Base of every error the tools report to the user (not a bug).

    Examples
    --------
    The CLIs exit with the error's code; bad input is also a ValueError:

    >>> [(cls.__name__, cls.exit_code) for cls in (MissionPlannerError, InputError, DataError, PlanningError)]
    [('MissionPlannerError', 1), ('InputError', 2), ('DataError', 3), ('PlanningError', 4)]
    >>> from missionplanner.scenario import parse_point
    >>> try:
    ...     parse_point("60.17", what="--start")
    ... except MissionPlannerError as err:
    ...     print(type(err).__name__, err.exit_code, isinstance(err, ValueError))
    InputError 2 True
    """

    exit_code = 1


class InputError(MissionPlannerError, ValueError):
    """Bad input from the user: a file, a coordinate, an option."""

    exit_code = 2


class DataError(MissionPlannerError):
    """Input data that cannot be used: malformed or empty map, towers file, mission file, log."""

    exit_code = 3


class PlanningError(MissionPlannerError):
    """The planner cannot do what was asked (no seed path, nothing feasible)."""

    exit_code = 4
