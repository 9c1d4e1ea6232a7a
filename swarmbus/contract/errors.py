"""The one exception type that the CLI turns into a one-paragraph message and a non-zero exit."""

import difflib


class SwarmbusError(Exception):
    """A user-facing error: its message names the file, the key and what is allowed."""


def unknown_name_message(what: str, name: str, known: list[str], of: str = "") -> str:
    """'unknown X "name" [of ...]. Did you mean ...? Known Xs [of ...]: ...' in one paragraph."""
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f' Did you mean "{close[0]}"?' if close else ""
    owner = f" {of}" if of else ""
    return f'unknown {what} "{name}"{owner}.{hint} Known {what}s{owner}: {", ".join(known) or "(none)"}.'
