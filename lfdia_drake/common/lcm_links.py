"""The ``lcm:CHANNEL`` command-line form and Drake's LCM link, with the project's errors."""

from __future__ import annotations

from lfdia_drake.common.errors import InputError


def lcm_channel(spec: str, *, option: str) -> str:
    """CHANNEL of ``spec`` = ``lcm:CHANNEL``; InputError naming ``option`` (e.g. ``--track``) otherwise."""
    kind, _, channel = spec.partition(":")
    if kind != "lcm" or not channel:
        raise InputError(f"{option} {spec!r}: expected lcm:CHANNEL")
    return channel


def open_lcm(url: str | None = None):
    """A ``pydrake.lcm.DrakeLcm`` on ``url`` (None: LCM's default); InputError naming ``--lcm-url`` if it fails."""
    from pydrake.lcm import DrakeLcm

    try:
        return DrakeLcm() if url is None else DrakeLcm(url)
    except RuntimeError as exc:
        raise InputError(f"--lcm-url {url}: {exc}") from None
