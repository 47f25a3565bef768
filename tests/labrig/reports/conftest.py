"""The identification report's tests use the hidden film the identify tests measure."""

from tests.labrig.identify.conftest import hidden_run  # noqa: F401
