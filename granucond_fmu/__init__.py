"""GranuCond: DC current and Joule heating through the contact network of a granular bed."""

__version__ = "0.1.0"
