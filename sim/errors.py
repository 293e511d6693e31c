"""The harness's exceptions: one base class, raised by the library, mapped once by the CLI.

- :class:`PosecalError`: the base; catch it to catch everything the harness raises on
  purpose.
- :class:`InputError` (also a ``ValueError``): bad input a user can fix (a file, an option,
  an array, an output path).
- :class:`DataSetError` (an :class:`InputError`): a data file that cannot be used; the
  message names the file, row and column.
- :class:`RankDeficientError` (an :class:`InputError`): a design that cannot identify every
  parameter (too few or too similar poses).

A solver that stops without converging raises nothing: it says so in its result
(``CalibrationResult.reason``, a ``StopReason``), and the caller decides.
"""

from __future__ import annotations


class PosecalError(Exception):
    """Base of every error the harness raises on purpose (one-line message)."""


class InputError(PosecalError, ValueError):
    """Bad input the user can fix; the message names the thing and the fix."""


class DataSetError(InputError):
    """A data file that cannot be used; the message names file, row and column."""


class RankDeficientError(InputError):
    """The poses cannot identify every parameter of the model."""
