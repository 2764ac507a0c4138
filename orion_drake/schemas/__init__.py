"""Validation of every file format the project reads (pydantic v2 models):
each reader validates a file whole on load, and each writer refuses what
its reader would reject. One module per format; a ``ValidationError`` is
turned into one ``OrionError`` line that names the file and the field
(``schemas.common.validated``)."""
