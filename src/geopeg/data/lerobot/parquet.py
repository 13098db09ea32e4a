"""Parquet files of LeRobot v3.0, written with pyarrow alone (no ``datasets``, no pandas).

- data files: the column types ``datasets`` gives LeRobot's features (a ``shape [1]`` feature
  is a scalar column, ``shape [D]`` a ``fixed_size_list<D>``; see ``get_hf_features_from_features``
  in src/lerobot/datasets/feature_utils.py) and the ``huggingface`` schema metadata that
  ``Dataset.with_format("arrow")`` carries; one row group per episode.
- episode files: ``pa.Table.from_pydict`` of the episode rows, as
  ``LeRobotDatasetMetadata._flush_metadata_buffer`` writes them.
- both roll to the next file when the next write would take the file past
  ``data_files_size_in_mb`` (the size estimated from the file's average bytes per row), the
  rule of ``DatasetWriter._save_episode_data``; snappy compression, dictionary encoding.
- tasks: what ``pandas.DataFrame({"task_index": ...}, index=Index(tasks, name="task"))
  .to_parquet`` writes, pandas metadata included, so ``pd.read_parquet`` restores the index.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from geopeg.data.lerobot.schema import update_chunk_file_indices

ARROW_TYPES = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(),
               "bool": pa.bool_(), "string": pa.string()}  # fmt: skip


def arrow_type(feature: dict[str, Any]) -> pa.DataType:
    value = ARROW_TYPES[feature["dtype"]]
    shape = list(feature["shape"])
    return value if shape == [1] else pa.list_(value, shape[0])


def hf_features(features: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``datasets.Features.to_dict()`` of the non-video features (datasets >= 4: ``List``)."""
    out: dict[str, Any] = {}
    for key, ft in features.items():
        if ft["dtype"] == "video":
            continue
        value = {"dtype": ft["dtype"], "_type": "Value"}
        shape = list(ft["shape"])
        out[key] = (
            value if shape == [1] else {"feature": value, "length": shape[0], "_type": "List"}
        )
    return out


def data_schema(features: dict[str, dict[str, Any]]) -> pa.Schema:
    fields = [pa.field(k, arrow_type(ft)) for k, ft in features.items() if ft["dtype"] != "video"]
    meta = {"huggingface": json.dumps({"info": {"features": hf_features(features)}})}
    return pa.schema(fields, metadata=meta)


def data_table(cols: dict[str, np.ndarray], features: dict[str, dict[str, Any]]) -> pa.Table:
    """One episode's frames as a table of ``data_schema(features)``; ``cols`` (N,) or (N, D)."""
    schema = data_schema(features)
    arrays = []
    for field in schema:
        value = np.ascontiguousarray(cols[field.name])
        if pa.types.is_fixed_size_list(field.type):
            flat = pa.array(value.reshape(-1), type=field.type.value_type)
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, field.type.list_size))
        else:
            arrays.append(pa.array(value.reshape(-1), type=field.type))
    return pa.Table.from_arrays(arrays, schema=schema)


class RollingParquetWriter:
    """Appends tables to ``template`` files (chunk/file indices), rolling past a size limit."""

    def __init__(self, root: Path, template: str, size_mb: float, chunks_size: int) -> None:
        self.root, self.template = root, template
        self.limit = size_mb * 1024**2
        self.chunks_size = chunks_size
        self.chunk, self.file = 0, 0
        self.writer: pq.ParquetWriter | None = None
        self.schema: pa.Schema | None = None
        self.rows = 0  # rows in the current file

    def _path(self) -> Path:
        return self.root / self.template.format(chunk_index=self.chunk, file_index=self.file)

    def _place(self, num_rows: int) -> tuple[int, int]:
        """Where the next ``num_rows`` rows go: this file, or the next one if they would
        take it past the limit."""
        if self.writer is not None and self.rows:
            size = self._path().stat().st_size
            if size + size / self.rows * num_rows >= self.limit:
                self.close()
                self.chunk, self.file = update_chunk_file_indices(
                    self.chunk, self.file, self.chunks_size
                )
        return self.chunk, self.file

    def write(self, table: pa.Table) -> tuple[int, int]:
        """Write ``table`` as one row group; returns its (chunk_index, file_index)."""
        where = self._place(table.num_rows)
        if self.writer is None:
            path = self._path()
            path.parent.mkdir(parents=True, exist_ok=True)
            self.schema = self.schema or table.schema
            self.writer = pq.ParquetWriter(
                path, self.schema, compression="snappy", use_dictionary=True
            )
            self.rows = 0
        self.writer.write_table(table.cast(self.schema))
        self.rows += table.num_rows
        return where

    def write_rows(self, rows: list[dict[str, Any]], prefix: str = "meta/episodes") -> None:
        """Episode rows (dicts of Python values); ``<prefix>/chunk_index`` and
        ``<prefix>/file_index`` are set here, last, to the file the rows land in."""
        chunk, file = self._place(len(rows))
        for row in rows:
            row[f"{prefix}/chunk_index"], row[f"{prefix}/file_index"] = chunk, file
        table = pa.Table.from_pydict({k: [r[k] for r in rows] for k in rows[0]})
        self.write(table)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def write_tasks(path: Path, tasks: dict[str, int]) -> None:
    """``meta/tasks.parquet``: column ``task_index`` and the index ``task`` (pandas layout)."""
    names = sorted(tasks, key=tasks.__getitem__)
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }  # fmt: skip
    schema = pa.schema(
        [pa.field("task_index", pa.int64()), pa.field("task", pa.string())],
        metadata={"pandas": json.dumps(pandas_meta)},
    )
    table = pa.Table.from_arrays(
        [pa.array([tasks[t] for t in names], pa.int64()), pa.array(names, pa.string())],
        schema=schema,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def read_tasks(path: Path) -> dict[int, str]:
    """task_index -> task of a ``meta/tasks.parquet`` (written by pandas or by us)."""
    table = pq.read_table(path)
    if "task" not in table.column_names:  # older files keep the task in a pandas index
        table = table.rename_columns(["task" if n == "__index_level_0__" else n
                                      for n in table.column_names])  # fmt: skip
    return dict(zip(table["task_index"].to_pylist(), table["task"].to_pylist(), strict=True))
