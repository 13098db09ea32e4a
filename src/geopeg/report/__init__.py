"""Reports: success tables in the paper's layouts (Markdown/CSV/LaTeX) and PNG plots,
from ``geopeg eval`` summaries and from the paper's own CSVs (``assets/paper_results``)."""

from geopeg.report.entries import (
    PAPER_MODELS,
    Entry,
    display_model,
    load_paper,
    load_results,
    load_wide_csv,
    paper_csv_names,
    parse_header,
)
from geopeg.report.results import ReportConfig, paper_report, results_report, standard_tables
from geopeg.report.tables import Cell, Table, comparison_table, models_table, objects_table

__all__ = [
    "PAPER_MODELS",
    "Cell",
    "Entry",
    "ReportConfig",
    "Table",
    "comparison_table",
    "display_model",
    "load_paper",
    "load_results",
    "load_wide_csv",
    "models_table",
    "objects_table",
    "paper_csv_names",
    "paper_report",
    "parse_header",
    "results_report",
    "standard_tables",
]
