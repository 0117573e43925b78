"""Exporters: CSV/Markdown tables, parquet frame tables and rerun recordings."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.export.atomic import atomic_path, write_text
    from ftlog.export.fleet import write_fleet_report
    from ftlog.export.identified import write_identification
    from ftlog.export.markdown import md_table
    from ftlog.export.rrd import write_rrd
    from ftlog.export.session import analyze_to, default_memory_limit, write_outputs
    from ftlog.export.tables import errors_frame, events_frame, frame_table, write_columns_parquet

# figures, a function named as its module, is imported from it
__all__ = [
    "analyze_to",
    "atomic_path",
    "default_memory_limit",
    "errors_frame",
    "events_frame",
    "frame_table",
    "md_table",
    "write_columns_parquet",
    "write_fleet_report",
    "write_identification",
    "write_outputs",
    "write_rrd",
    "write_text",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "atomic": "atomic_path write_text",
        "fleet": "write_fleet_report",
        "identified": "write_identification",
        "markdown": "md_table",
        "rrd": "write_rrd",
        "session": "analyze_to default_memory_limit write_outputs",
        "tables": "errors_frame events_frame frame_table write_columns_parquet",
    },
)
