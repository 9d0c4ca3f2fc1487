"""The ``v2c-data`` command line: one group, commands registered from small modules."""

from __future__ import annotations

import importlib

import click

from v2c_data import __version__

from .common import GuardedGroup

# (module, command attribute) pairs; each module stays thin and calls the library.
COMMANDS = [
    ("annotations", "import_cmd"),
    ("annotations", "export_cmd"),
    ("annotations", "validate_cmd"),
    ("annotations", "info_cmd"),
    ("segment", "segment_cmd"),
    ("newvideos", "add_videos_cmd"),
    ("newvideos", "propose_cmd"),
    ("tag_actions", "tag_actions_cmd"),
    ("split_report", "split_cmd"),
    ("split_report", "report_cmd"),
    ("features", "extract_features_cmd"),
    ("features", "import_features_cmd"),
    ("training", "train_baseline_cmd"),
    ("training", "evaluate_cmd"),
    ("training", "predict_cmd"),
    ("demo", "demo_cmd"),
    ("query", "query_cmd"),
    ("card", "card_cmd"),
    ("annotate", "edit_cmd"),
    ("annotate", "add_cmd"),
    ("annotate", "delete_cmd"),
    ("annotate", "split_clip_cmd"),
    ("annotate", "merge_clips_cmd"),
    ("annotate", "relabel_cmd"),
    ("annotate", "history_cmd"),
    ("annotate", "diff_cmd"),
    ("annotate", "tag_cmd"),
    ("annotate", "revert_cmd"),
    ("annotate", "accept_cmd"),
    ("annotate", "reject_cmd"),
    ("annotate", "review_queue_cmd"),
    ("annotate", "compact_cmd"),
    ("annotate", "agree_cmd"),
    ("annotate", "adjudicate_cmd"),
    ("review", "review_cmd"),
    ("review", "serve_media_cmd"),
    ("team", "users_cmd"),
    ("team", "serve_cmd"),
    ("team", "assign_cmd"),
    ("doctor", "doctor_cmd"),
]


@click.group(cls=GuardedGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="v2c-data")
def cli() -> None:
    """v2c-data: from demonstration videos and annotations to a video-to-command dataset.

    A dataset is a directory; every command takes it as its first argument.

    \b
    Typical pipeline:
      v2c-data import DS --format iit-v2c train.txt test.txt
      v2c-data segment DS --videos /data/breakfast
      v2c-data tag-actions DS
      v2c-data split DS --keep-released
      v2c-data report DS
      v2c-data extract-features DS --cnn resnet50
      v2c-data train-baseline DS --features resnet50

    \b
    Try it on generated data:
      v2c-data demo /tmp/v2c-demo
    """


for _mod, _attr in COMMANDS:
    # Every module must import: a missing one is a packaging mistake, not a silent gap.
    cli.add_command(getattr(importlib.import_module(f".{_mod}", __package__), _attr))


def main() -> None:
    cli(prog_name="v2c-data")


if __name__ == "__main__":
    main()
