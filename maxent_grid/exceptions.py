"""Warnings and exceptions raised by maxent_grid."""


class ConvergenceWarning(UserWarning):
    """An iterative solver stopped before reaching its stated tolerance.

    The message names the knob to turn (``max_iter``, ``tol`` or ``discount``).
    """


class StuckMassError(ValueError):
    """Probability mass reached a non-terminal state with no allowed action (a dead end).

    A ``ValueError``; both backends of :func:`~maxent_grid.expected_visitation` and
    :func:`~maxent_grid.forward_visitation` raise it with the same message.
    """
