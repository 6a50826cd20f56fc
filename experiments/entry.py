"""How the experiments' scripts run as commands (`python -m experiments.NAME`)."""
import sys


def run(main, name, expected=(), code=2):
    """Exits with main()'s return code; an error of a type in `expected` (bad input, a failed
    measurement: what the script can explain) becomes one line `name: message` on stderr and
    exit code `code`. Any other exception keeps its traceback."""
    try:
        sys.exit(main())
    except expected as e:
        print(f"{name}: {e}", file=sys.stderr)
        sys.exit(code)
