"""The review page and the team server are one web app (issue 31): one front door, one
permission table that every route is in, errors mapped to statuses in one place, and
background work that starts with the app, not with a service object."""

from __future__ import annotations

import threading

from starlette.routing import Route
from starlette.testclient import TestClient

from team_helpers import PASSWORD, weak_hashing
from v2c_data import annotate as an
from v2c_data.examples import example_dataset
from v2c_data.journal.commit import _COALESCING
from v2c_data.review.app import FrontDoor, TokenAuth, create_app
from v2c_data.review.permissions import PAGE_WRITES, ROUTES
from v2c_data.review.service import ReviewService

HOST = "testserver"


def _dataset():
    return example_dataset("v_1\n0 9\nrighthand carry spatula\n\nv_2\n10 19\nlefthand open lid\n\n")


def _team(root):
    from v2c_data.team.db import TeamDB
    from v2c_data.team.server import build_app
    from v2c_data.team.service import TeamService
    from v2c_data.team.users import add_user

    weak_hashing()
    db = TeamDB(root)
    add_user(db, "ada", "admin", PASSWORD)
    add_user(db, "rita", "reviewer", PASSWORD)
    svc = TeamService(root, db, default_queue="all")
    return svc, build_app(svc, hosts={HOST})


def _names(app: FrontDoor) -> list[str | None]:
    return [getattr(r, "name", None) for r in app.app.routes]


def test_every_route_of_both_servers_is_named_and_in_the_permission_table(tmp_path):
    review = create_app(ReviewService(_dataset(), actor="rev"), token="t", hosts={HOST})
    _, team = _team(_dataset())
    names = _names(review) + _names(team)
    assert None not in names
    missing = sorted(n for n in names if n not in ROUTES)
    assert not missing, f"routes without a permission (add them to review/permissions.py): {missing}"
    assert {"login", "logout", "events", "team.progress"} <= set(_names(team))  # ordinary routes of the app
    assert set(PAGE_WRITES) <= set(names)


def test_a_route_missing_from_the_table_is_closed_to_everyone_even_admins(tmp_path):
    svc, app = _team(_dataset())
    app.app.router.routes.append(Route("/api/new-thing", lambda request: None, methods=["GET"], name="new-thing"))
    c = TestClient(app, base_url=f"http://{HOST}")
    r = c.post(
        "/login",
        data={"username": "ada", "password": PASSWORD},
        headers={"origin": f"http://{HOST}"},
        follow_redirects=False,
    )
    assert r.status_code == 303
    r = c.get("/api/new-thing")
    assert r.status_code == 403 and "no entry in the permission table" in r.json()["error"]
    assert c.get("/api/session").status_code == 200  # the admin is logged in; only that route is closed
    token = create_app(ReviewService(_dataset(), actor="rev"), token="t", hosts={HOST})
    token.app.router.routes.append(Route("/api/new-thing", lambda request: None, methods=["GET"], name="new-thing"))
    r = TestClient(token, base_url=f"http://{HOST}", cookies={"v2c_review": "t"}).get("/api/new-thing")
    assert r.status_code == 403 and "no entry in the permission table" in r.json()["error"]  # the local page too


def test_errors_carry_their_status_and_the_actor_comes_from_authentication(tmp_path):
    root = _dataset()
    app = create_app(ReviewService(root, actor="someone-else"), TokenAuth("t", actor="rev"), hosts={HOST})
    c = TestClient(app, base_url=f"http://{HOST}", cookies={"v2c_review": "t"})
    w = {"origin": f"http://{HOST}"}
    assert c.get("/api/clip/nope").status_code == 404
    v = c.get("/api/clip/v_1").json()["version"]
    r = c.post("/api/clip/v_1/edit", json={"base_version": v, "end": 8, "reason": "late"}, headers=w)
    assert r.status_code == 200, r.text
    assert an.history(root, "v_1")[-1].actor == "rev"  # the principal's actor, not the service's default
    r = c.post("/api/clip/v_1/edit", json={"base_version": v, "end": 7, "reason": "stale"}, headers=w)
    assert r.status_code == 409 and r.json()["stale"] is True
    r = c.post("/api/clip/v_1/edit", json={"base_version": r.json()["current_version"], "end": 15}, headers=w)
    assert r.status_code == 422  # over v_2: the clip rules refuse it
    r = c.post("/api/clip/v_1/edit", content=b"end=3", headers={**w, "content-type": "text/plain"})
    assert r.status_code == 415


def test_a_service_starts_nothing_until_the_app_starts_it(tmp_path):
    root = _dataset()
    before = {t.name for t in threading.enumerate()}
    svc = ReviewService(root, actor="rev")
    assert str(root.resolve()) not in _COALESCING  # a CLI helper that builds a service starts no flusher
    assert not {t.name for t in threading.enumerate()} - before - {"v2c-preview"}
    app = create_app(svc, token="t", hosts={HOST})
    with TestClient(app, base_url=f"http://{HOST}"):  # runs the lifespan: start, then close
        assert str(root.resolve()) in _COALESCING
        assert svc._tagger is not None or svc._tagger_error is not None  # warmed up before the first request


def test_create_on_a_gap_takes_an_override_action_like_an_edit(tmp_path):
    """A verb that implies no action class: the create is refused (422) unless the page sends
    the class chosen in the override field, as an edit does."""
    from review_helpers import make_review_dataset

    root = make_review_dataset(tmp_path, tag=True)
    classes = sorted({r["action"] for r in an.read_clips(root).to_pylist() if r.get("action")})
    assert classes, "the tagged dataset has action classes"
    app = create_app(ReviewService(root, actor="rev"), TokenAuth("t", actor="rev"), hosts={HOST})
    c = TestClient(app, base_url=f"http://{HOST}", cookies={"v2c_review": "t"})
    w = {"origin": f"http://{HOST}"}
    video = "P03_cam01_P03_coffee"  # clips 0-165, then a 12-frame gap
    gap = {"start": 166, "end": 176, "command": "righthand wiggle spatula"}
    r = c.post(f"/api/video/{video}/create", json={**gap, "base_version": an.current_version(root)}, headers=w)
    assert r.status_code == 422, r.text
    r = c.post(
        f"/api/video/{video}/create",
        json={**gap, "action": classes[0], "base_version": an.current_version(root)},
        headers=w,
    )
    assert r.status_code == 200, r.text
    assert r.json()["clip"]["action"] == classes[0] and r.json()["clip"]["command"] == gap["command"]
