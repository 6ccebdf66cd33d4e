"""The ``lcm:CHANNEL`` command-line form and Drake's LCM link, with the project's errors."""

from __future__ import annotations

from lfdia_drake.common.errors import InputError

#: the providers compiled into Drake's LCM (``libdrake_vendor_lcm``): for any other scheme ``DrakeLcm`` prints
#: ``LCM provider "..." not found`` and returns a link that never sends or receives, so it is refused here
LCM_PROVIDERS = ("udpm", "mpudpm", "tcpq", "memq", "file")


def lcm_channel(spec: str, *, option: str) -> str:
    """CHANNEL of ``spec`` = ``lcm:CHANNEL``; InputError naming ``option`` (e.g. ``--track``) otherwise."""
    kind, _, channel = spec.partition(":")
    if kind != "lcm" or not channel:
        raise InputError(f"{option} {spec!r}: expected lcm:CHANNEL")
    return channel


def check_lcm_url(url: str | None, *, option: str = "--lcm-url") -> str | None:
    """``url`` if Drake's LCM can open it (``PROVIDER://...``, PROVIDER one of :data:`LCM_PROVIDERS`) or None
    (LCM's default); InputError naming ``option`` and the value otherwise."""
    if url is None:
        return None
    scheme, sep, _ = url.partition("://")
    if not sep or scheme not in LCM_PROVIDERS:
        raise InputError(f"{option} {url!r}: expected PROVIDER://..., PROVIDER one of {', '.join(LCM_PROVIDERS)}")
    return url


def open_lcm(url: str | None = None, *, option: str = "--lcm-url"):
    """A ``pydrake.lcm.DrakeLcm`` on ``url`` (None: LCM's default); InputError naming ``option`` if ``url``'s
    provider is not one Drake's LCM has (:func:`check_lcm_url`) or the opening fails."""
    from pydrake.lcm import DrakeLcm

    check_lcm_url(url, option=option)
    try:
        return DrakeLcm() if url is None else DrakeLcm(url)
    except RuntimeError as exc:
        raise InputError(f"{option} {url}: {exc}") from None
