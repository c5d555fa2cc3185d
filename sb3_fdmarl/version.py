"""The version of sb3_fdmarl (read by setup.cfg and written into every saved team's manifest)."""

__version__ = "0.1.0"
