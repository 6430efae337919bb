"""The hjreach version (recorded in every solution's attrs)."""

__version__ = "0.1.0"
