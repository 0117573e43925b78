"""Exporters: CSV/Markdown tables, parquet frame tables and rerun recordings."""
