"""The JSON files the stages write (run.json, scene/meta.json, preprocess/report.json, result.json),
each a pydantic model with a layout version: written and read only through its model.

A reader refuses a file whose ``schema_version`` is newer than the code's (upgrade gautoao) and
one that does not validate (the message names the first bad field and how to rebuild the file).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from .errors import CaptureError, GautoaoError

_R = TypeVar("_R", bound="StageRecord")


class StageRecord(BaseModel):
    """Base of a stage's JSON record. Subclasses set ``FILE``, ``SCHEMA`` and ``REBUILD`` and
    declare ``schema_version: int = SCHEMA``."""

    model_config = ConfigDict(extra="forbid")

    #: The file's name in its folder.
    FILE: ClassVar[str] = ""
    #: The layout version this code writes and the newest it reads.
    SCHEMA: ClassVar[int] = 1
    #: How to rebuild the file (the fix named when it does not read).
    REBUILD: ClassVar[str] = "re-run the stage that wrote it"

    schema_version: int

    def write(self, path: Path, *, durable: bool = True) -> None:
        """Write the record as indented JSON, atomically (``durable`` as in ``atomic_write_bytes``)."""
        from .capture import atomic_write_bytes

        data = json.dumps(self.model_dump(mode="json"), indent=2) + "\n"
        atomic_write_bytes(Path(path), data.encode(), durable=durable)

    @classmethod
    def from_data(cls: type[_R], data: Any, where: Path | str) -> _R:
        """The record of parsed JSON ``data`` read from ``where``; GautoaoError when it does not fit."""
        try:
            rec = cls.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            field = ".".join(str(p) for p in err["loc"]) or "(top level)"
            raise GautoaoError(f"{where}: not a valid {cls.FILE} ({field}: {err['msg']}); {cls.REBUILD}") from None
        if rec.schema_version > cls.SCHEMA:
            raise GautoaoError(f"{where}: {cls.FILE} schema {rec.schema_version} is newer than this gautoao "
                               f"({cls.SCHEMA}); upgrade gautoao")
        return rec

    @classmethod
    def read(cls: type[_R], path: Path | str) -> _R:
        """Read and validate the record at ``path``; GautoaoError when it is missing, not JSON or invalid."""
        from .capture import load_json

        path = Path(path)
        try:
            data = load_json(path)
        except CaptureError as exc:  # missing, unreadable, not JSON
            raise GautoaoError(f"{exc}; {cls.REBUILD}") from None
        return cls.from_data(data, path)
