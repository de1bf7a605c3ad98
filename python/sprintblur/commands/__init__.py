"""Subcommands of the ``sprintblur`` CLI, one module each, discovered by ``sprintblur.cli``."""
