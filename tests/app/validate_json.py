#!/usr/bin/python3
"""validate_json.py SCHEMA FILE...: validates each JSON file against SCHEMA with python3-jsonschema (Debian).
Exit 0 when all are valid; 1 with the errors otherwise; 3 when jsonschema is missing (scripts/setup installs it)."""
import json
import sys

try:
    import jsonschema
except ImportError:
    print("validate_json.py: python3-jsonschema is not installed (scripts/setup installs it)", file=sys.stderr)
    sys.exit(3)

schema = json.load(open(sys.argv[1]))
jsonschema.Draft202012Validator.check_schema(schema)
validator = jsonschema.Draft202012Validator(schema)
bad = 0
for path in sys.argv[2:]:
    errors = sorted(validator.iter_errors(json.load(open(path))), key=lambda e: list(e.path))
    for e in errors[:20]:
        print(f"{path}: {'/'.join(str(p) for p in e.path)}: {e.message}", file=sys.stderr)
    bad += bool(errors)
    print(f"{path}: {'valid' if not errors else f'{len(errors)} errors'}")
sys.exit(1 if bad else 0)
