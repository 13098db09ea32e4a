"""``geopeg report``: parse a ReportConfig, write the report
(``geopeg.report.results.write_report``) and print it. The tables and files:
``geopeg.report.results``."""

from __future__ import annotations

from geopeg.report.results import ReportConfig, write_report


def main(argv: list[str]) -> int:
    import tyro

    cfg = tyro.cli(ReportConfig, args=argv)
    path = write_report(cfg)
    if cfg.index is not None:
        print(f"report: wrote {path}")
        return 0
    print(path.read_text())
    if cfg.curves:
        print(
            f"report: wrote {path.parent}/ (curves.md, curves.csv, one curve_<variation>.png each)"
        )
        return 0
    print(f"report: wrote {path.parent}/ ({', '.join(cfg.formats)}{', png' if cfg.plots else ''})")
    if cfg.html:
        print(f"report: open {path.parent / 'report.html'} in a browser")
    return 0
