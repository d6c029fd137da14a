"""Command templates of bindings: placeholders and the check against the wire protocol."""

from __future__ import annotations

import string

from decoder.protocol import VERBS, ErrorCode, ProtocolError, parse_request

from .units import did_you_mean

__all__ = ["PLACEHOLDERS", "TARGET_VERBS", "validate_template"]

PLACEHOLDERS: dict[str, str] = {"arm": "left", "speed": "0.5", "target": "0.5 0.0 -0.1",
                                "approach": "0.1"}
"""Placeholders a command template may use, with the sample values used to validate it."""
TARGET_VERBS: frozenset[str] = frozenset({"MOVE"})
"""Verbs whose templates may use ``{target}`` (a pointed spot: ``X Y Z [frame=NAME]``)."""


def validate_template(template: str) -> str | None:
    """Why a command template is invalid, or None if it is fine.

    Placeholders must be among :data:`PLACEHOLDERS`; the template, with sample
    values substituted, must parse with the decoder's protocol parser and must
    not carry a sequence number (the link adds one). A template starting with
    ``@`` is a controller directive (``@mode``, ``@task``, ``@save``), checked by
    :func:`gesture_bridge.control.gesture.check_directive`.
    """
    if template.lstrip().startswith("@"):
        from gesture_bridge.control.gesture import check_directive

        return check_directive(template.strip())
    try:
        for _, f, spec, conv in string.Formatter().parse(template):
            if f is None:
                continue
            if f not in PLACEHOLDERS:
                return (f"unknown placeholder {{{f}}}" + did_you_mean(f, PLACEHOLDERS)
                        + f" (use {', '.join('{' + p + '}' for p in PLACEHOLDERS)})")
            if spec or conv:
                return f"placeholder {{{f}}} takes no format spec or conversion"
        line = template.format_map(PLACEHOLDERS)
    except ValueError as e:
        return f"bad template: {e}"
    uses_target = any(f == "target" for _, f, _, _ in string.Formatter().parse(template))
    verb = line.split()[0].upper() if line.split() else ""
    if uses_target and verb not in TARGET_VERBS:
        return (f"{{target}} (the pointed spot) is only for {', '.join(sorted(TARGET_VERBS))}, "
                f"not {verb or 'an empty command'}")
    try:
        req = parse_request(line)
    except ProtocolError as e:
        if e.code == ErrorCode.UNKNOWN_VERB:
            verb = line.split()[0] if line.split() else line
            return f"unknown verb {verb!r}" + did_you_mean(verb.upper(), sorted(VERBS))
        return f"{e.code.value}: {e.message}"
    if req.seq is not None:
        return "a binding must not start with a sequence number (the link numbers requests)"
    return None
