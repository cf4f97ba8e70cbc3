"""Run the symexp CLI as ``python -m symexp_cli``."""

from .cli import main

if __name__ == "__main__":
    main()
