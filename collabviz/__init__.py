"""collabviz: see every stage of the collaborative action pipeline, tune it live."""

__version__ = "0.1.0"
