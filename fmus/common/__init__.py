"""Shared framework of the components: parameter and port tables, units, the FMU wrapper base."""
