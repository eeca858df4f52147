"""The study scripts' argument parsers: named after the command that runs them
(python -m studies.<name>), every option's help ending with its default."""

import argparse
import sys
import textwrap
from pathlib import Path

__all__ = [
    "StudyProg",
    "HelpFormatter",
    "StudyParser",
]


def StudyProg(argv0: str | None = None) -> str | None:
    """The command that runs the script `argv0` (default sys.argv[0]): "python
    -m studies" for studies/__main__.py, "python -m studies.<name>" for
    studies/<name>.py; None (argparse's own name) for anything else."""
    path = Path(sys.argv[0] if argv0 is None else argv0)
    if path.parent.name != "studies" or path.suffix != ".py":
        return None
    return "python -m studies" + ("" if path.stem == "__main__" else f".{path.stem}")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's lines (a study's docstring) and ends each
    option's help with its default, "(default: VALUE)", unless the help
    already says it (names "default"); a flag's default is "off". An
    option whose default is None must say in its help what leaving it out does
    (the tests check that every study option's help names its default)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            "default" in text
            or not action.option_strings
            or action.default is argparse.SUPPRESS
        ):
            return text
        if action.nargs == 0:
            return f"{text} (default: off)"
        if action.default is None:
            return text
        return f"{text} (default: %(default)s)"


def StudyParser(description: str | None, **options) -> argparse.ArgumentParser:
    """An ArgumentParser named for its command (`StudyProg`) that names each
    option's default (`HelpFormatter`) and keeps the description's lines (the
    epilog is wrapped); `options` go to ArgumentParser."""
    if options.get("epilog"):
        options["epilog"] = textwrap.fill(options["epilog"], width=79)
    options.setdefault("prog", StudyProg())
    options.setdefault("formatter_class", HelpFormatter)
    return argparse.ArgumentParser(description=description, **options)
