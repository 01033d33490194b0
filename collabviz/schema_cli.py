"""``collabviz schema``: the v1 detections format as a JSON Schema, for your own converters."""

from __future__ import annotations

import json


def add_commands(sub) -> None:
    p = sub.add_parser("schema", help="print the collabviz.detections v1 format as a JSON Schema "
                       "(validate your own converter's output with it)")
    p.set_defaults(handler=cmd_schema)


def cmd_schema(args) -> int:
    from pipeline.schema import detections_schema
    print(json.dumps(detections_schema(), indent=1))
    return 0
