"""Exceptions that the command line turns into one-line messages and non-zero exits."""


class InputError(ValueError):
    """Bad user input (scene, option, knot, ...). The message names the field and the allowed range."""


class MissingDependency(ImportError):
    """A system package (dolfinx, gmsh, petsc4py) is not importable."""


SETUP_HINT = "run `make setup` (installs the Debian FEniCSx stack and the .venv)"


def missing(what: str, exc: Exception | None = None) -> MissingDependency:
    """Build the one clear error raised when `what` cannot be imported."""
    detail = f" ({exc})" if exc else ""
    return MissingDependency(f"{what} is not available{detail}: {SETUP_HINT}")
