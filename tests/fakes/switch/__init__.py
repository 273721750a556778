"""A component with a parameter of every FMI type, an Enumeration among them (tests/interop/test_fmi3.py)."""
