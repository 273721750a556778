"""Small components built into FMUs by the tests (they import ``fmus.common`` from the host)."""
