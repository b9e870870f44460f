"""The application layer: the ``fricjax`` command, the demo, the fair comparison and the docs
generator (a thin shell over the library).
"""
