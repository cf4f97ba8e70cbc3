"""Run the symexp CLI as ``python -m symexp_cli``."""

from .cli import run

if __name__ == "__main__":
    run()
