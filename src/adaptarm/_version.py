"""The project's version, in one place (read by ``pyproject.toml`` and part of every sweep run's identity)."""

__version__ = "0.2.0.dev0"
