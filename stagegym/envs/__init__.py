"""One adapter module per simulator: ``toy`` (built-in), ``maniskill``, ``metaworld``,
``robosuite``. Each imports its simulator only when a task is made."""
