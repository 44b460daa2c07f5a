"""`python -m train fit --config train/configs/<model>.yaml [--print_config]` (train/cli.py)."""
from .cli import main

if __name__ == "__main__":
    main()
