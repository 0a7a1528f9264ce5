"""``python -m objnav.cli``: the same commands as the ``objnav`` console script."""

from objnav.cli import app

app(prog_name="objnav")
