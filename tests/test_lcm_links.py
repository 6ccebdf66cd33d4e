"""``--lcm-url``: a URL whose provider Drake's LCM does not have is refused with the flag and value named.

Drake's own ``DrakeLcm`` does not raise for an unknown provider: it prints
``LCM provider "..." not found`` and hands back a link that never sends nor
receives, so ``reproduce --track`` would run on blind until its tracker went
stale. The test shows that behaviour of Drake's (in a subprocess, since it
prints from C) as the reason for the refusal, and that every provider the
project accepts is one Drake's LCM opens without that complaint.
"""

import subprocess
import sys

import pytest

from lfdia_drake.common.errors import InputError
from lfdia_drake.common.lcm_links import LCM_PROVIDERS, check_lcm_url, open_lcm

OPEN = "from pydrake.lcm import DrakeLcm; import sys; DrakeLcm(sys.argv[1]); print('opened')"


def _drake_opens(url: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", OPEN, url], capture_output=True, text=True, timeout=120)


@pytest.mark.timeout(150)
def test_drake_itself_takes_an_unknown_provider_without_an_error():
    run = _drake_opens("bogus://x")
    assert run.returncode == 0 and "opened" in run.stdout  # no exception: the reason for the project's check
    assert 'provider "bogus" not found' in run.stderr


@pytest.mark.timeout(300)
def test_every_accepted_provider_is_one_drakes_lcm_has(tmp_path):
    urls = {"udpm": "udpm://239.255.76.67:7691?ttl=0", "mpudpm": "mpudpm://239.255.76.67:7692?ttl=0",
            "tcpq": "tcpq://127.0.0.61:7693", "memq": "memq://", "file": f"file://{tmp_path / 'log.lcm'}?mode=w"}
    assert set(urls) == set(LCM_PROVIDERS)
    for url in urls.values():
        assert check_lcm_url(url) == url
        run = _drake_opens(url)
        assert run.returncode == 0 and "not found" not in run.stderr, (url, run.stderr)


@pytest.mark.parametrize("url", ["bogus://x", "UDPM://239.255.76.67:7667", "udpm", "239.255.76.67:7667", ""])
def test_a_url_drakes_lcm_cannot_open_is_refused_naming_the_flag_and_value(url):
    with pytest.raises(InputError, match=f"^--lcm-url '{url}': expected PROVIDER://...") as exc:
        open_lcm(url)
    assert "\n" not in str(exc.value)
    with pytest.raises(InputError, match="^--obstacles-from-url 'bogus://x'"):
        check_lcm_url("bogus://x", option="--obstacles-from-url")


def test_memq_opens_and_carries_a_message():
    lcm, got = open_lcm("memq://"), []
    lcm.Subscribe("LINKS", got.append)
    lcm.Publish("LINKS", b"abc")
    assert lcm.HandleSubscriptions(0) == 1 and got == [b"abc"]
    assert check_lcm_url(None) is None


@pytest.mark.timeout(120)
def test_reproduce_track_refuses_the_url_before_any_work(tmp_path, capsys):
    from lfdia_drake.cli import main

    out = tmp_path / "r"
    code = main(["reproduce", str(tmp_path / "no_task.json"), "--scenario", "pick_place_example", "--out", str(out),
                 "--track", "lcm:X", "--lcm-url", "bogus://x"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--lcm-url 'bogus://x': expected PROVIDER://" in err and "no_task.json" not in err  # before the task
    assert not out.exists()


@pytest.mark.timeout(120)
def test_ur_sim_publish_tracking_refuses_the_url(capsys):
    from lfdia_drake.cli import main

    code = main(["ur-sim", "--scenario", "pick_place_example", "--host", "127.0.0.62", "--duration", "0.1",
                 "--publish-tracking", "lcm:X", "--lcm-url", "bogus://x"])
    assert code == 2
    assert "--lcm-url 'bogus://x': expected PROVIDER://" in capsys.readouterr().err


def test_the_gui_lcm_source_refuses_the_url():
    from lfdia_drake.apps.gui.sources import LcmSource

    with pytest.raises(InputError, match="^--lcm-url 'bogus://x'"):
        LcmSource("X", url="bogus://x")
