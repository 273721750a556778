"""Test fake: a clock that reports its own time and the input it held over its last step."""
