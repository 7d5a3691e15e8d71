#!/usr/bin/env python3
"""Validates cwp's JSON outputs against the schemas in docs/schemas/.

Usage: validate.py SCHEMA_DIR PATH... [--exclude GLOB]... [--quiet]

Each PATH is a JSON file or a directory, searched recursively for *.json. The
schema of a file is chosen by its top-level "format" field: SCHEMA_DIR/FORMAT.schema.json
(the schema whose "properties.format.const" is FORMAT). A file without a "format",
or with one no schema describes, fails. Every failure is one line on stdout,
"FILE: JSON_PATH: message"; the exit status is 0 when every file is valid, 1 when
one is not, 2 on a usage error or an invalid schema. Needs only the standard library
and the jsonschema package (4.x; Debian 12's python3-jsonschema is 4.10).
"""

import argparse
import fnmatch
import json
import os
import pathlib
import sys

import jsonschema

# Schemas refer to each other by file name ("cwp-common.schema.json#/$defs/NAME"),
# which editors and other tools resolve relative to the referring file as well.
SCHEMA_SUFFIX = ".schema.json"


def json_path(parts):
    """The JSON path of an instance location, e.g. $.controllers.c0["held_out"] or $.runs[3]."""
    out = "$"
    for p in parts:
        if isinstance(p, int):
            out += "[%d]" % p
        elif p.replace("_", "").isalnum() and not p[:1].isdigit():
            out += "." + p
        else:
            out += "[" + json.dumps(p) + "]"
    return out


def _reject_constant(name):
    # cwp never writes NaN or Infinity (they are not JSON); Python would accept them.
    raise ValueError("%s is not valid JSON (non-finite numbers are written as null)" % name)


def load_json(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f, parse_constant=_reject_constant)


class Schemas:
    """Every *.schema.json of a directory, and a validator per declared format."""

    def __init__(self, schema_dir):
        self.dir = schema_dir
        self.by_name = {}  # file name -> schema document
        self.by_format = {}  # format -> file name
        names = sorted(n for n in os.listdir(schema_dir) if n.endswith(SCHEMA_SUFFIX))
        if not names:
            raise ValueError("%s: no *%s files" % (schema_dir, SCHEMA_SUFFIX))
        for name in names:
            path = os.path.join(schema_dir, name)
            try:
                schema = load_json(path)
            except ValueError as e:
                raise ValueError("%s: %s" % (path, e)) from e
            cls = jsonschema.validators.validator_for(schema)
            try:
                cls.check_schema(schema)
            except jsonschema.exceptions.SchemaError as e:
                raise ValueError("%s: not a valid schema: %s at %s" % (path, e.message, json_path(e.path))) from e
            # In memory, each schema gets its file's URI as "$id": the base against
            # which the relative references between them resolve.
            schema = dict(schema)
            schema.setdefault("$id", pathlib.Path(path).resolve().as_uri())
            self.by_name[name] = schema
            fmt = schema.get("properties", {}).get("format", {}).get("const")
            if fmt is None:
                continue  # shared definitions (cwp-common.schema.json)
            if name != fmt + SCHEMA_SUFFIX:
                raise ValueError("%s: describes format '%s'; name it %s%s" % (path, fmt, fmt, SCHEMA_SUFFIX))
            self.by_format[fmt] = name
        self._validators = {}

    def validator(self, fmt):
        name = self.by_format[fmt]
        if name not in self._validators:
            schema = self.by_name[name]
            cls = jsonschema.validators.validator_for(schema)
            self._validators[name] = self._make(cls, schema)
        return self._validators[name]

    def _make(self, cls, schema):
        store = {s["$id"]: s for s in self.by_name.values()}
        try:  # jsonschema >= 4.18: a registry of the schemas (RefResolver is deprecated there)
            from referencing import Registry, Resource
            from referencing.jsonschema import DRAFT202012

            registry = Registry().with_resources(
                (uri, Resource.from_contents(s, default_specification=DRAFT202012)) for uri, s in store.items())
            return cls(schema, registry=registry)
        except (ImportError, TypeError):  # jsonschema 4.0 - 4.17 (Debian 12: 4.10)
            return cls(schema, resolver=jsonschema.RefResolver.from_schema(schema, store=store))


def validate_file(schemas, path):
    """Returns (format or None, ["FILE: PATH: message", ...])."""
    try:
        doc = load_json(path)
    except (OSError, ValueError) as e:
        return None, ["%s: $: cannot read JSON: %s" % (path, e)]
    if not isinstance(doc, dict):
        return None, ["%s: $: not a JSON object" % path]
    fmt = doc.get("format")
    if not isinstance(fmt, str):
        return None, ["%s: $.format: missing or not a string: every cwp output names its format "
                      "(one of %s)" % (path, ", ".join(sorted(schemas.by_format)))]
    if fmt not in schemas.by_format:
        return fmt, ["%s: $.format: no schema for format '%s' in %s" % (path, fmt, schemas.dir)]
    errors = sorted(schemas.validator(fmt).iter_errors(doc), key=lambda e: (list(map(str, e.absolute_path)), e.message))
    return fmt, ["%s: %s: %s" % (path, json_path(e.absolute_path), e.message) for e in errors]


def expand(paths, excludes):
    """The JSON files of PATHs (directories recursively, sorted); errors for missing or empty ones."""
    files, errors = [], []
    for p in paths:
        if os.path.isdir(p):
            found = []
            for root, dirs, names in os.walk(p):
                dirs.sort()
                for n in sorted(names):
                    f = os.path.join(root, n)
                    rel = os.path.relpath(f, p)
                    if n.endswith(".json") and not any(fnmatch.fnmatch(rel, g) for g in excludes):
                        found.append(f)
            if not found:
                errors.append("%s: no JSON files" % p)
            files += found
        elif os.path.isfile(p):
            files.append(p)
        else:
            errors.append("%s: no such file or directory" % p)
    return files, errors


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("schema_dir", help="the directory of the *.schema.json files (docs/schemas)")
    ap.add_argument("paths", nargs="+", help="JSON files, or directories searched recursively for *.json")
    ap.add_argument("--exclude", action="append", default=[], metavar="GLOB",
                    help="skip files whose path relative to a directory argument matches (e.g. 'config/*')")
    ap.add_argument("--quiet", action="store_true", help="print failures only")
    args = ap.parse_args(argv)
    try:
        schemas = Schemas(args.schema_dir)
    except (OSError, ValueError) as e:
        print("validate.py: %s" % e, file=sys.stderr)
        return 2
    files, failures = expand(args.paths, args.exclude)
    formats = set()
    for f in files:
        fmt, errs = validate_file(schemas, f)
        failures += errs
        if fmt and not errs:
            formats.add(fmt)
    for line in failures:
        print(line)
    if not args.quiet:
        print("validate.py: %d file(s), %d failure(s); formats: %s"
              % (len(files), len(failures), ", ".join(sorted(formats)) or "none"), file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
