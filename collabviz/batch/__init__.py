"""``collabviz batch``: many inputs, one result each, and what they add up to.

``command`` is the driver (inputs, skipping, writing, aggregates), ``work``
one input inside a worker, ``engines`` the local process pool and Ray,
``aggregate`` the Parquet table, the summary and the plan library.
"""

from .command import add_commands

__all__ = ["add_commands"]
