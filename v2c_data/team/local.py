"""Local writes on a team dataset: who may make them, since no one logs in.

A dataset with ``team.sqlite`` is worked on through the team server, where the audit log's
actor is the logged-in user. The local commands (the one-person review page and the edit
commands: edit, add, delete, split, merge, relabel, accept, reject, revert, tag) do not log
anyone in, and they do everything regardless of role; so on a team dataset their actor must
be one of the team's **admins** (the role that may do everything anyway). Any other name,
made up or an annotator's or a reviewer's, is refused before anything is written: those
people work through the team server. The rule keeps the log's names honest; it is no
authentication (whoever may write the dataset directory may also write ``team.sqlite``).

>>> from v2c_data.examples import example_dataset
>>> from .db import TeamDB
>>> from .users import add_user
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n")
>>> local_actor(root, "anyone")  # not a team dataset: as given
'anyone'
>>> _ = add_user(TeamDB(root), "ada", "admin", "pa55word!")
>>> local_actor(root, "ada")
'ada'
"""

from __future__ import annotations

import os
from pathlib import Path

from ..annotate.actor import resolve_actor
from .db import DB_FILE, TeamDB
from .errors import TeamError
from .names import name_key
from .users import list_users


def is_team_dataset(dataset: str | os.PathLike) -> bool:
    """Whether the dataset at ``dataset`` has a team (``team.sqlite``)."""
    return (Path(dataset) / DB_FILE).is_file()


def local_actor(dataset: str | os.PathLike, actor: str | None) -> str | None:
    """The actor a local write on ``dataset`` may use: ``actor`` unchanged on a dataset without
    a team; on a team dataset the resolved name (``actor``, else ``$V2C_ACTOR``, else the login
    name) when it is one of the team's admins, else :class:`TeamError`."""
    if not is_team_dataset(dataset):
        return actor
    name = resolve_actor(actor)
    users = {name_key(u.name): u for u in list_users(TeamDB(dataset))}
    user = users.get(name_key(name))
    if user is not None and user.role == "admin":
        return user.name
    admins = sorted(u.name for u in users.values() if u.role == "admin")
    who = f"{name!r} is a team {user.role}" if user is not None else f"{name!r} is not one of its users"
    raise TeamError(
        f"{Path(dataset)} is a team dataset ({DB_FILE}): local changes are made as one of its admins "
        f"({', '.join(admins) or 'none yet'}), and {who}; the team works through the team server "
        "(v2c-data serve), where the log names the logged-in user"
    )


__all__ = ["local_actor", "is_team_dataset"]
