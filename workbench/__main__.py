"""``python -m workbench``: the ``wb`` command line (the same commands, options and exit codes)."""

from workbench.cli import main

if __name__ == "__main__":
    main()
