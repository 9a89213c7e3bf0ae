"""One module per schema revision, oldest first (``0001_...``); never edit a released one."""
