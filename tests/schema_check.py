"""Checks a run log's messages against the JSON schemas its own channels declare (test-only: jsonschema)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
from mcap.reader import make_reader


def iter_schema_violations(path: str | Path) -> Iterator[str]:
    """Messages that violate their channel's JSON schema, one line each."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        validators: dict[int, Any] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is None:
                yield f"{channel.topic}: no schema"
                continue
            if schema.id not in validators:
                body = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(body)
                cls.check_schema(body)
                validators[schema.id] = cls(body)
            for err in validators[schema.id].iter_errors(json.loads(message.data)):
                yield f"{channel.topic} ({schema.name}): {err.message} at {list(err.absolute_path)}"
