"""One adapter module per simulator: ``toy`` and ``toy_stack`` (built-in), ``maniskill``,
``metaworld``, ``robosuite``, ``robotics``. Each imports its simulator only when a task is
made."""
