"""Validate summary.json / report.json documents against their JSON Schemas (docs/spec/)."""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

SPEC = Path(__file__).resolve().parents[1] / "docs" / "spec"


@lru_cache(maxsize=None)
def validator(name: str):
    """The Draft 2020-12 validator of ``docs/spec/<name>.schema.json`` (name: summary, report)."""
    import jsonschema
    schema = json.loads((SPEC / f"{name}.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def assert_valid(doc: dict | Path | str, name: str) -> None:
    """Fail with every schema violation of ``doc`` (a dict or a JSON file) listed."""
    if not isinstance(doc, dict):
        doc = json.loads(Path(doc).read_text())
    errors = sorted(validator(name).iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        lines = [f"  {'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message[:200]}" for e in errors[:20]]
        raise AssertionError(
            f"{name}.json does not match docs/spec/{name}.schema.json ({len(errors)} errors):\n"
            + "\n".join(lines)
            + f"\na new or changed key: describe it in docs/spec/{name}.schema.json, then run "
              "`.venv/bin/python scripts/gen_refs.py`")
