"""antfleet: the command line and the process launcher."""

__version__ = "0.1.0"
