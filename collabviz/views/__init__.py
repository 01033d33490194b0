"""What a recording shows, one module per view (``registry.VIEWS`` lists them).

The package imports nothing itself, so ``views.base`` (``Content``, ``Roots``)
loads without rerun; ``registry`` loads every view.
"""
