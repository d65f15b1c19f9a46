# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror``: the headless command line (see ``cli.py``)."""

from .cli import main
from .session import exit_process

if __name__ == "__main__":  # not in a worker process that multiprocessing spawns from here
    exit_process(main())
