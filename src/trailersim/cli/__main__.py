"""``python -m trailersim.cli``: the ``trailersim`` command."""

from trailersim.cli import main

if __name__ == "__main__":
    main()
