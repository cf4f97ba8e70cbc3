"""Run the symexp CLI as ``python -m symexp_cli``."""

from .cli import program

if __name__ == "__main__":
    program()
