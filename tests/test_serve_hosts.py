"""``serve`` and ``review`` share one host rule (issue 31's drift): every spelling of a wildcard is one.

``v2c-data serve --host ::0`` used to bind every interface (plain HTTP, Host check passing for
loopback names) for ``::0``, ``0``, ``0x0``, ``0.0.0.00``, ``00``, ``0.0``, ``0:0::0``; only
``0.0.0.0`` and ``::`` were refused, and ``[::]`` failed with a resolver error.
"""

from __future__ import annotations

import pytest

from conftest import run_cli
from team_helpers import PASSWORD, weak_hashing
from v2c_data.errors import ConfigError
from v2c_data.review.server import listen_address
from v2c_data.team.server import ServeOptions, _checked

SPELLINGS = ["::0", "0", "0x0", "0.0.0.00", "00", "0.0", "0:0::0", "[::]", "0.0.0.0", "::", ""]


@pytest.mark.parametrize("host", SPELLINGS)
def test_every_wildcard_spelling_is_refused_by_serve_without_public_urls_and_by_review(host):
    with pytest.raises(ConfigError, match="wildcard"):
        _checked(ServeOptions(host=host, port=0))
    with pytest.raises(ConfigError, match="wildcard"):
        listen_address(host)
    # behind a proxy that names the public URL, a wildcard may be what the admin wants
    assert _checked(
        ServeOptions(host=host, port=0, public_urls=["https://team.example.org"], forwarded_allow_ips="127.0.0.1")
    ).wildcard


def test_bracketed_and_plain_loopback_addresses_listen(tmp_path):
    assert listen_address("[::1]").loopback and listen_address("::1").address == "::1"
    assert not _checked(ServeOptions(host="127.0.0.1", port=0)).wildcard


def test_the_serve_command_refuses_a_wildcard_before_listening(tmp_path):
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.team.db import TeamDB
    from v2c_data.team.users import add_user
    from conftest import write_iit

    weak_hashing()
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", [("v_1", 0, 9, "wait")])], "iit-v2c")
    add_user(TeamDB(tmp_path / "ds"), "ada", "admin", PASSWORD)
    for host in ("::0", "0x0", "[::]"):
        p = run_cli("serve", tmp_path / "ds", "--host", host, "--port", "0")
        assert p.returncode == 1 and "wildcard" in p.stderr and "http://" not in p.stdout, (host, p.stderr)
