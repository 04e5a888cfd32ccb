"""Command-line interface: thin wrappers over library functions (see main.py)."""
