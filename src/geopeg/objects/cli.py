"""``geopeg objects export|show``: parse an ExportConfig or ShowConfig and run it
(``geopeg.objects.catalogue``)."""

from __future__ import annotations

import tyro

from geopeg.objects.catalogue import ExportConfig, ShowConfig, run_export, run_show

# ``geopeg objects <name>`` -> its config (docs/DESIGN.md lists them; a test compares)
SUBCOMMANDS: dict[str, type] = {"export": ExportConfig, "show": ShowConfig}


def main(argv: list[str]) -> int:
    """Entry point of ``geopeg objects``: parse ``argv`` with tyro and run the subcommand."""
    cfg = tyro.extras.subcommand_cli_from_dict(
        SUBCOMMANDS,
        prog="geopeg objects",
        description="Peg/hole object pairs: export meshes + URDFs, or draw a contact sheet.",
        args=argv,
    )
    if isinstance(cfg, ExportConfig):
        run_export(cfg)  # one line per pair as it is written
    else:
        print(f"wrote {run_show(cfg)}")
    return 0
