"""card: write the dataset card DS/README.md."""

from __future__ import annotations

import click

from v2c_data.card import write_card

from .common import console, dataset_arg


@click.command("card")
@dataset_arg()
@click.option(
    "--license",
    "license_",
    default=None,
    help="License of the dataset (an SPDX id such as cc-by-4.0); kept for later runs.",
)
@click.option("--citation", default=None, help="How to cite the dataset (BibTeX or text); kept for later runs.")
def card_cmd(dataset, license_, citation):
    """Write DATASET/README.md: sizes, splits, class distribution (table and figure),
    clip lengths, features, how it was made (tool version, annotation log, source
    checksums), license and citation.

    \b
    Example:
      v2c-data card mydata --license cc-by-4.0 --citation "@misc{mydata, ...}"
    """
    p = write_card(dataset, license=license_, citation=citation)
    console.print(f"wrote {p}")
